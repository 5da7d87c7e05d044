"""The AFC's certified IN for arms of 2, 3 and 4 joints: what the certificate costs, grid against branch and bound.

A plain script, not a test: nothing here is asserted. For each robot (the packaged one, and
the packaged base carrying a generated arm, :mod:`mm_pin.model.generated`), ``afc_inertia``
designs the diagonal IN certified over the arm's whole joint box, payloads 0-2 kg at the tip
and every body's inertia within +/-20 % (the defaults), by

* ``grid``: the box's corners on a tensor grid of ``--grid`` points per joint, every one in the
  semidefinite program (``grid^n_arm`` corners; run for two joints only unless ``--grid-all``);
* ``branch-and-bound``: the box split only where the design binds, the program solved over a
  small active set of corners, then the design verified over every cell
  (:func:`mm_pin.design.branch_and_bound`).

Each cell's bound between its corners comes from M_r's trigonometric-polynomial structure
(:func:`mm_pin.design.mass_model`): the certificate holds for every configuration in the box,
not only at the samples. Timed on the process's CPU clock, one design each (the cost is
seconds to minutes; repeats would not change the picture).

    python bench/bench_design.py [--json bench/results/design-DATE.json] [--max-cells 200000]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import bench_layouts  # noqa: E402
from _protocol import environment, render, write_json  # noqa: E402

import mm_pin as mp  # noqa: E402
from mm_pin.design import InfeasibleDesignError, afc_inertia  # noqa: E402


def robots() -> dict[str, mp.MobileManipulator]:
    """bench_layouts' robots of up to four joints (the sizes the design is measured for)."""
    return {label: robot for label, robot in bench_layouts.robots().items() if robot.layout.n_arm <= 4}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", type=Path, default=None, help="also write the numbers as JSON here")
    parser.add_argument("--grid", type=int, default=25, help="grid points per joint (default 25)")
    parser.add_argument("--grid-all", action="store_true", help="run the grid beyond two joints too")
    parser.add_argument("--max-cells", type=int, default=200_000, help="branch and bound's cell budget")
    args = parser.parse_args()
    report: dict[str, dict[str, object]] = {}
    rows: list[tuple[str, str]] = []
    for label, robot in robots().items():
        n_arm = robot.layout.n_arm
        methods = ["grid", "branch-and-bound"] if (n_arm <= 2 or args.grid_all) else ["branch-and-bound"]
        entry: dict[str, object] = {"n_arm": n_arm, "joints": [j.name for j in robot.layout.arm]}
        for method in methods:
            t0 = time.process_time()
            try:
                design = afc_inertia(robot, method=method, grid=args.grid, max_cells=args.max_cells)
            except InfeasibleDesignError as error:
                seconds = time.process_time() - t0
                entry[method] = {"seconds": seconds, "refused": str(error)}
                rows.append((f"{label}: {method}", f"{seconds:8.2f} s  refused: {error}"))
                continue
            seconds = time.process_time() - t0
            entry[method] = {
                "seconds": seconds,
                "gamma": design.gamma,
                "cells": design.cells,
                "sdp_points": design.sdp_points,
                "IN": design.IN.tolist(),
            }
            rows.append(
                (
                    f"{label}: {method}",
                    f"{seconds:8.2f} s  gamma {design.gamma:.5f}  cells {design.cells:7d}  "
                    f"corners in the program {design.sdp_points:4d}",
                )
            )
        if n_arm > 2 and not args.grid_all:
            entry["grid_corners_it_would_need"] = args.grid**n_arm
        report[label] = entry
    print(render(rows))
    write_json(
        args.json,
        {
            **environment(),
            "clock": "process CPU time",
            "payload_kg": 2.0,
            "inertia_error": 0.2,
            "grid": args.grid,
            "max_cells": args.max_cells,
            "robots": report,
        },
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
