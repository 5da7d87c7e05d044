"""The stability maps of analysis/stability_map.py: the law differenced plain, compiled, and on k processes.

A plain script, not a test (the equality of the maps is a test: ``tests/test_stability.py``;
here it is also checked and printed). The four maps of the analysis script (RAC-AFC over
(IN, filter cut-off) and RAC-PIAFC over (IN_P, IN_I), for the wheels and for the joints) on
an ``--n`` x ``--n`` grid each, the plant linearised once, timed on the wall clock (minimum
over ``--repeats``), in three ways in one run:

* ``plain step``: every linearisation differences the law's step as plain Python (the
  compiled step hidden, as before this was made fast);
* ``compiled step``: the law's step compiled once and differenced through its C adapter;
* ``compiled step, k processes``: the same, the rows on ``--workers`` forked processes.

    python bench/bench_map.py [--n 24] [--workers 2] [--repeats 1] [--json bench/results/map-DATE.json]
                              [--baseline CHECKOUT]

``--n 24`` is the analysis script's full grid: 4 x 576 = 2304 points. ``--baseline`` also times
the same maps on another checkout of mm_pin (its own ``mm_pin/`` and ``analysis/``, one process, in a
subprocess of this Python), e.g. the commit before this was made fast::

    git worktree add /tmp/mm_pin-before 4b91bce
    python bench/bench_map.py --baseline /tmp/mm_pin-before
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent / "analysis"))

from _protocol import environment, render, write_json  # noqa: E402
from stability_map import inertia_filter_map, piafc_map  # noqa: E402

from mm_pin.experiments.scenarios import TUNED_GAINS, paper_reference  # noqa: E402
from mm_pin.laws import RACAFC  # noqa: E402
from mm_pin.laws import compile as law_compile  # noqa: E402
from mm_pin.model.robot import MobileManipulator  # noqa: E402
from mm_pin.stability.linearise import LinearPlant, linear_plant, operating_point  # noqa: E402
from mm_pin.stability.maps import GROUPS, StabilityMap  # noqa: E402


def maps(plant: LinearPlant, n: int, workers: int) -> list[StabilityMap]:
    """The analysis script's four maps on an n x n grid."""
    out = []
    for group in GROUPS:
        out.append(inertia_filter_map(plant, group, np.linspace(0.05, 7.0, n), np.geomspace(2.0, 500.0, n), workers))
        out.append(piafc_map(plant, group, np.linspace(0.05, 3.0, n), np.geomspace(1e-3, 1e3, n), workers))
    return out


#: The maps on another checkout, run as ``python -c`` with that checkout first on sys.path.
BASELINE = """
import sys, time, numpy as np
root, n, out = sys.argv[1], int(sys.argv[2]), sys.argv[3]
sys.path[:0] = [root + "/analysis", root]
from stability_map import inertia_filter_map, piafc_map
from mm_pin.experiments.scenarios import TUNED_GAINS, paper_reference
from mm_pin.laws import RACAFC
from mm_pin.model.robot import MobileManipulator
from mm_pin.stability.linearise import linear_plant, operating_point
from mm_pin.stability.maps import GROUPS
import mm_pin
assert mm_pin.__file__.startswith(root), mm_pin.__file__
robot, ref = MobileManipulator.from_urdf(), paper_reference()
plant = linear_plant(robot, operating_point(robot, ref, RACAFC(robot, ref, TUNED_GAINS.rac, TUNED_GAINS.IN)))
t0 = time.perf_counter()
maps = []
for group in GROUPS:
    maps.append(inertia_filter_map(plant, group, np.linspace(0.05, 7.0, n), np.geomspace(2.0, 500.0, n)))
    maps.append(piafc_map(plant, group, np.linspace(0.05, 3.0, n), np.geomspace(1e-3, 1e3, n)))
seconds = time.perf_counter() - t0
np.save(out, np.array([[m.values, m.margin] for m in maps]))
print(seconds)
"""


def baseline(root: Path, n: int) -> tuple[float, np.ndarray]:
    """Seconds and the maps (values, margin) of the checkout at ``root``."""
    with tempfile.TemporaryDirectory() as folder:
        out = Path(folder) / "maps.npy"
        done = subprocess.run(
            [sys.executable, "-c", BASELINE, str(root.resolve()), str(n), str(out)],
            capture_output=True,
            text=True,
            cwd=folder,
            check=False,
        )
        if done.returncode != 0:
            raise SystemExit(f"bench_map.py: the baseline at {root} failed:\n{done.stderr}")
        return float(done.stdout.split()[-1]), np.load(out)


def timed(fn: Callable[[], list[StabilityMap]], repeats: int) -> tuple[float, list[StabilityMap]]:
    best, result = float("inf"), []
    for _ in range(repeats):
        t0 = time.perf_counter()
        result = fn()
        best = min(best, time.perf_counter() - t0)
    return best, result


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=24, help="grid points per axis (default 24, the script's)")
    parser.add_argument("--workers", type=int, default=2, help="processes of the parallel run (default 2)")
    parser.add_argument("--repeats", type=int, default=1, help="repeats, the minimum is kept (default 1)")
    parser.add_argument("--json", type=Path, default=None, help="also write the numbers as JSON here")
    parser.add_argument("--baseline", type=Path, default=None, help="another checkout to time the same maps on")
    args = parser.parse_args()
    robot = MobileManipulator.from_urdf()
    ref = paper_reference()
    plant = linear_plant(robot, operating_point(robot, ref, RACAFC(robot, ref, TUNED_GAINS.rac, TUNED_GAINS.IN)))
    points = 4 * args.n**2
    maps(plant, 2, 1)  # compile the laws' steps (or load them from the cache) outside the timing

    hidden = law_compile.built_step
    law_compile.built_step = lambda step, spec: None  # type: ignore[assignment]
    try:
        plain_s, plain = timed(lambda: maps(plant, args.n, 1), args.repeats)
    finally:
        law_compile.built_step = hidden  # type: ignore[assignment]
    compiled_s, compiled = timed(lambda: maps(plant, args.n, 1), args.repeats)
    parallel_s, parallel = timed(lambda: maps(plant, args.n, args.workers), args.repeats)

    def difference(a: list[StabilityMap], b: list[StabilityMap]) -> dict[str, float]:
        radius = max(float(np.abs(x.values - y.values).max()) for x, y in zip(a, b, strict=True))
        margin = max(float(np.abs(x.margin - y.margin).max()) for x, y in zip(a, b, strict=True))
        return {"growth_radius": radius, "margin": margin}

    report: dict[str, Any] = {
        **environment(),
        "clock": "wall, minimum over repeats",
        "repeats": args.repeats,
        "points": points,
        "workers": args.workers,
        "plain_step_s": plain_s,
        "compiled_step_s": compiled_s,
        "compiled_parallel_s": parallel_s,
        "speed_up_compiled": plain_s / compiled_s,
        "speed_up_parallel": plain_s / parallel_s,
        "parallel_efficiency": compiled_s / (args.workers * parallel_s),
        "compiled_vs_plain_max_difference": difference(plain, compiled),
        "parallel_vs_one_max_difference": difference(compiled, parallel),
    }
    rows = [
        ("points", f"{points} (4 maps of {args.n} x {args.n})"),
        ("plain step, 1 process", f"{plain_s:8.2f} s  {1e3 * plain_s / points:.2f} ms per point"),
        ("compiled step, 1 process", f"{compiled_s:8.2f} s  x{plain_s / compiled_s:.2f}"),
        (f"compiled step, {args.workers} processes", f"{parallel_s:8.2f} s  x{plain_s / parallel_s:.2f}"),
        ("compiled vs plain, max difference", str(report["compiled_vs_plain_max_difference"])),
        (f"{args.workers} processes vs 1, max difference", str(report["parallel_vs_one_max_difference"])),
    ]
    if args.baseline is not None:
        before_s, before = baseline(args.baseline, args.n)
        now = np.array([[m.values, m.margin] for m in parallel])
        report["baseline"] = {
            "checkout": str(args.baseline),
            "seconds": before_s,
            "speed_up_parallel": before_s / parallel_s,
            "speed_up_compiled": before_s / compiled_s,
            "max_difference": {
                "growth_radius": float(np.abs(before[:, 0] - now[:, 0]).max()),
                "margin": float(np.abs(before[:, 1] - now[:, 1]).max()),
            },
        }
        rows += [
            (f"baseline {args.baseline}, 1 process", f"{before_s:8.2f} s"),
            ("  this checkout, 1 process", f"x{before_s / compiled_s:.2f}"),
            (f"  this checkout, {args.workers} processes", f"x{before_s / parallel_s:.2f}"),
            ("  max difference", str(report["baseline"]["max_difference"])),
        ]
    print(render(rows))
    write_json(args.json, report)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
