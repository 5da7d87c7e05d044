"""Your own law against the built-ins: examples/sliding_mode.py, RAC-PIAFC and computed torque under vibration.

The three laws run the paper's task from its start under the paper's vibration; the
comparison's metrics are printed as a Markdown table, the runs are saved to ``--out`` and the
tip error of each over time is plotted there (``tip_error.png``). Nothing in ``--out`` is
overwritten unless ``--force`` is given. The first run compiles the sliding-mode law with
numba (a few seconds; cached after).

    python examples/compare_own_law.py [--out compare_own_law] [--duration 5] [--force]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

import mm_pin as mp
from mm_pin.experiments.metrics import track_errors

HERE = Path(__file__).resolve().parent


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("compare_own_law"), help="folder of the runs and the figure")
    parser.add_argument("--duration", type=float, default=5.0, help="simulated seconds (default 5)")
    parser.add_argument("--force", action="store_true", help="replace what an earlier run wrote to --out")
    args = parser.parse_args()
    figure = args.out / "tip_error.png"
    if figure.exists() and not args.force:
        print(f"compare_own_law.py: error: {figure} exists; pass --force to replace it", file=sys.stderr)
        return 2
    robot = mp.MobileManipulator.from_urdf()
    laws = [f"{HERE / 'sliding_mode.py'}:SlidingMode", "rac-piafc", "computed-torque"]
    try:
        scenario = mp.Scenario(name="vibration", duration=args.duration, disturbance=mp.Vibration.paper())
        table = mp.compare(laws, [scenario], robot=robot, out_dir=args.out, overwrite=args.force)
    except mp.MMPinError as exc:
        print(f"compare_own_law.py: error: {exc}", file=sys.stderr)
        return 2
    print(table.to_markdown())
    fig, ax = plt.subplots(figsize=(7, 3.5))
    for (controller, _), run in table.results.items():
        errors = track_errors(robot, run, mp.paper_reference())
        ax.semilogy(errors.t, 1e3 * errors.tip, label=controller)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("tip error [mm]")
    ax.set_title(f"the paper's task under vibration, {args.duration:g} s")
    ax.legend()
    fig.tight_layout()
    fig.savefig(figure, dpi=100)
    print(f"wrote {figure} and the runs to {args.out}/")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
