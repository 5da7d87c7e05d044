"""RAC-AFC and RAC-PIAFC on the paper's circle under its vibration, replayed side by side in one HTML file.

The runs start at the paper's initial state with the tuned gains and the drives' limits; the
file is meshcat's self-contained page (viewer, scene and animation, no network needed). It is
never overwritten unless ``--force`` is given.

    python examples/replay_html.py [replay.html] [--duration 3] [--force]
"""

from __future__ import annotations

import argparse
import sys

import mm_pin as mp
from mm_pin.viz.replays import export_html


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("output", nargs="?", default="replay.html", help="the HTML file to write (default replay.html)")
    parser.add_argument("--duration", type=float, default=3.0, help="simulated seconds (default 3)")
    parser.add_argument("--force", action="store_true", help="overwrite the file if it exists")
    args = parser.parse_args()
    robot = mp.MobileManipulator.from_urdf()
    q0, nu0 = mp.paper_initial_state(robot)
    reference, g = mp.paper_reference(), mp.TUNED_GAINS
    laws = {
        "RAC-AFC": mp.RACAFC(robot, reference, g.rac, g.IN),
        "RAC-PIAFC": mp.RACPIAFC(robot, reference, g.rac, g.IN_P, g.IN_I, 1e-3),
    }
    try:
        runs = [
            mp.Simulator(robot).run(law, q0, nu0, args.duration, disturbance=mp.Vibration.paper())
            for law in laws.values()
        ]
        path = export_html(runs, args.output, robot, overwrite=args.force, names=list(laws))
    except mp.MMPinError as exc:
        print(f"replay_html.py: error: {exc}", file=sys.stderr)
        return 2
    for name, run in zip(laws, runs, strict=True):
        print(f"{name}: {run.metadata['status']}, {len(run)} samples")
    print(f"wrote {path} ({path.stat().st_size / 1e6:.1f} MB): open it in a browser")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
