"""``mm-pin tune``: the AFC's inertia IN (or PIAFC's IN_P, IN_I), certified over the joint box (:mod:`mm_pin.design`).

It prints the design and a ``[gains]`` snippet that ``--config`` accepts.
"""

from __future__ import annotations

import argparse
import json
from typing import Any

import numpy as np

from mm_pin.cli.common import load_robot, non_negative_float, output_file, positive_float, positive_int, run_config

NAME = "tune"
HELP = "the AFC's inertia IN (or PIAFC's IN_P, IN_I), certified over the joint box, payloads and errors"
DESCRIPTION = (
    "Designs the diagonal IN that minimises the AFC estimator's worst contraction "
    "rho(I - M_r^-1 IN) over every arm angle within the URDF's limits, every payload and every inertia error "
    "in the given ranges (a semidefinite program; mm_pin.design.afc_inertia), or with --law rac-piafc the "
    "IN_P, IN_I that minimise the PIAFC estimator's radius. Prints a [gains] snippet that --config accepts."
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The law, the ranges certified over, the full loop's ceiling and the output."""
    parser.add_argument(
        "--law", choices=("rac-afc", "rac-piafc"), default="rac-afc", help="whose inertia (default rac-afc)"
    )
    parser.add_argument("--payload", type=non_negative_float, default=2.0, help="largest payload in kg (default 2)")
    parser.add_argument(
        "--inertia-error", type=non_negative_float, default=0.2, help="relative inertia error, +/- (default 0.2)"
    )
    parser.add_argument(
        "--grid", type=positive_int, default=33, help="grid corners per arm coordinate (default 33; --method grid)"
    )
    parser.add_argument(
        "--gamma", type=non_negative_float, default=None, help="ask for this contraction (radius) instead"
    )
    parser.add_argument(
        "--Kd",
        type=non_negative_float,
        default=260.0,
        help="the RAC's arm velocity gain in 1/s (default 260, the tuned gains'): keep eig(M_r^-1 IN) "
        "below the full loop's 2/(1 + Kd Ts/2) too (PIAFC: 2 IN_P + Ts IN_I below 4 M_r/(1 + Kd Ts/2)); "
        "0 for the estimator's bound alone",
    )
    parser.add_argument(
        "--Ts", type=positive_float, default=1e-3, help="sampling period in s, with --Kd (default 0.001)"
    )
    parser.add_argument(
        "--method",
        choices=("grid", "branch-and-bound"),
        default=None,
        help="how the joint box is covered: a grid of --grid corners per coordinate, or adaptive cells "
        "(default: the grid for an arm of at most two joints, branch and bound beyond)",
    )
    parser.add_argument(
        "--gain-margin",
        type=positive_float,
        default=None,
        help="RAC-AFC: scale IN to keep this gain margin to the loop's fast boundary over the whole set "
        "(certified; a factor > 1, for example 1.35, a disk margin of 0.3 on that boundary); default: the "
        "least-gamma IN as it is",
    )
    parser.add_argument(
        "--around-task",
        type=positive_float,
        default=None,
        metavar="HALF",
        help="certify over the [task]'s start posture +/- HALF [rad or m] per arm coordinate (clipped to the URDF's "
        "limits; a continuous joint's arc may cross pi) instead of the whole joint box: needs --config with a [task]",
    )
    parser.add_argument(
        "--config",
        default=None,
        metavar="FILE.toml",
        help="take the robot from its [robot], the RAC gains from its [gains] and the circle the margins are "
        "measured on from its [task]",
    )
    parser.add_argument("-o", "--output", default=None, metavar="FILE.toml", help="write the [gains] snippet here")
    parser.add_argument("--force", action="store_true", help="overwrite an existing --output file")
    parser.add_argument("--json", action="store_true", help="print the design as JSON")


def _loop_margins(robot: Any, design: Any, config: Any, Ts: float) -> dict[str, Any]:
    """The designed law's full loop, linearised on the [task]'s circle (or the paper's): sampled margins."""
    from dataclasses import replace

    from mm_pin.errors import MMPinError
    from mm_pin.experiments.margins import margins_table
    from mm_pin.experiments.scenarios import task_reference

    gains = config.gain_set(None, robot)
    if design.IN_I is None:
        gains = replace(gains, IN=design.IN, name="tuned here")
    else:
        gains = replace(gains, IN_P=design.IN, IN_I=design.IN_I, name="tuned here")
    reference = config.task.circle(robot) if config.task is not None else task_reference(robot)
    try:
        record = margins_table(robot, [design.law], [gains], Ts=Ts, reference=reference)[0]
    except MMPinError as exc:
        return {"error": f"no linear model of the full loop: {exc}"}
    keys = ("stable", "disk_margin", "sensitivity_peak", "spectral_radius")
    out = {k: record.get(k) for k in keys}
    out["at"] = reference.name
    return out


def run(args: argparse.Namespace) -> int:
    """``mm-pin tune``: the AFC's diagonal IN, certified over the robot's joint box (mm_pin.design)."""
    from mm_pin.design import afc_inertia, piafc_inertia
    from mm_pin.design.mass_model import box_around
    from mm_pin.errors import InvalidInputError
    from mm_pin.files import write_bytes

    config = run_config(args)
    output = output_file(args.output, (".toml",), args.force) if args.output is not None else None
    robot = load_robot(args, config)
    box = None
    if args.around_task is not None:
        if config.task is None:
            raise InvalidInputError("--around-task needs a run file with a [task] (--config FILE.toml)")
        q0, _ = config.task.start(robot)
        box = box_around(robot, q0[robot.layout.arm_q], args.around_task)
    common = {
        "payload_kg": args.payload,
        "inertia_error": args.inertia_error,
        "grid": args.grid,
        "Ts": args.Ts,
        "box": box,
        "method": args.method,
    }
    Kd = args.Kd if args.Kd > 0 else None
    if args.law == "rac-piafc":
        if args.gain_margin is not None:
            raise InvalidInputError("--gain-margin is RAC-AFC's (the PIAFC design has no such scaling)")
        design = piafc_inertia(robot, rho=args.gamma, Kd=Kd, **common)
    else:
        design = afc_inertia(robot, gamma=args.gamma, Kd=Kd, gain_margin=args.gain_margin, **common)
    loop = _loop_margins(robot, design, config, args.Ts)
    actuators = ", ".join(robot.layout.actuator_names)
    if args.json:
        record = {
            "law": design.law,
            "IN": design.IN.tolist(),
            "IN_I": None if design.IN_I is None else design.IN_I.tolist(),
            "gamma": design.gamma,
            "gamma_grid": design.gamma_grid,
            "gain_margin": None if not np.isfinite(design.gain_margin) else design.gain_margin,
            "joint_box": [list(b) for b in design.joint_box],
            "payload_kg": design.payload_kg,
            "inertia_error": design.inertia_error,
            "method": design.method,
            "grid": list(design.grid),
            "cells": design.cells,
            "cell_margin": design.cell_margin,
            "sampled": loop,
        }
        print(json.dumps(record, indent=1))
    else:
        print(f"robot: {robot.source}")
        if design.IN_I is None:
            print(
                f"IN = {np.round(design.IN, 6).tolist()} kg m^2 ({actuators}): "
                f"estimator rho(I - M_r^-1 IN) <= {design.gamma:.4f} (stable below 1), gain margin "
                f"{design.gain_margin:.3g} to the loop's fast boundary"
            )
        else:
            print(
                f"IN_P = {np.round(design.IN, 6).tolist()} kg m^2, IN_I = {np.round(design.IN_I, 6).tolist()} "
                f"kg m^2/s ({actuators}): PIAFC estimator radius <= {design.gamma:.4f} "
                "(stable below 1)"
            )
        box_text = ", ".join(
            f"{name} in [{lo:.4g}, {hi:.4g}]"
            for name, (lo, hi) in zip(robot.layout.arm_coordinates, design.joint_box, strict=True)
        )
        cover = (
            f"between the {' x '.join(str(g) for g in design.grid)} grid corners too"
            if design.method == "grid"
            else f"{design.cells} cells of branch and bound"
        )
        print(
            f"  certified for {box_text} ({cover}), payload 0-{design.payload_kg:g} kg, "
            f"inertia +/-{100 * design.inertia_error:g} %; the estimator and its gain margin, not the full loop"
        )
        if "error" in loop:
            print(f"  sampled: {loop['error']}")
        else:
            print(
                f"  sampled, not certified: the full {design.law} loop linearised on {loop['at']}: "
                f"{'stable' if loop['stable'] else 'NOT stable'}"
                + (
                    f", disk margin {loop['disk_margin']:.3g}, |S|max {loop['sensitivity_peak']:.3g}"
                    if loop["stable"]
                    else ""
                )
            )
        print(design.toml(), end="")
    if output is not None:
        write_bytes(output, design.toml().encode("utf-8"), overwrite=args.force)
        print(f"saved {output} (pass it as --config)")
    return 0
