"""``mm-pin tune``: the AFC's inertia IN (or PIAFC's IN_P, IN_I), certified over the joint box (:mod:`mm_pin.design`).

It prints the design and a ``[gains]`` snippet that ``--config`` accepts.
"""

from __future__ import annotations

import argparse
import json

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
    parser.add_argument("--grid", type=positive_int, default=33, help="grid corners per arm angle (default 33)")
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
    parser.add_argument("--config", default=None, metavar="FILE.toml", help="take the robot from its [robot].urdf")
    parser.add_argument("-o", "--output", default=None, metavar="FILE.toml", help="write the [gains] snippet here")
    parser.add_argument("--force", action="store_true", help="overwrite an existing --output file")
    parser.add_argument("--json", action="store_true", help="print the design as JSON")


def run(args: argparse.Namespace) -> int:
    """``mm-pin tune``: the AFC's diagonal IN, certified over the robot's joint box (mm_pin.design)."""
    from mm_pin.design import afc_inertia, piafc_inertia
    from mm_pin.files import write_bytes

    config = run_config(args)
    output = output_file(args.output, (".toml",), args.force) if args.output is not None else None
    robot = load_robot(args, config)
    common = {"payload_kg": args.payload, "inertia_error": args.inertia_error, "grid": args.grid, "Ts": args.Ts}
    Kd = args.Kd if args.Kd > 0 else None
    if args.law == "rac-piafc":
        design = piafc_inertia(robot, rho=args.gamma, Kd=Kd, **common)
    else:
        design = afc_inertia(robot, gamma=args.gamma, Kd=Kd, **common)
    actuators = ", ".join(robot.layout.actuator_names)
    if args.json:
        record = {
            "law": design.law,
            "IN": design.IN.tolist(),
            "IN_I": None if design.IN_I is None else design.IN_I.tolist(),
            "gamma": design.gamma,
            "gamma_grid": design.gamma_grid,
            "joint_box": [list(b) for b in design.joint_box],
            "payload_kg": design.payload_kg,
            "inertia_error": design.inertia_error,
            "grid": list(design.grid),
            "cell_margin": design.cell_margin,
        }
        print(json.dumps(record, indent=1))
    else:
        (a1, b1), (a2, b2) = design.joint_box
        print(f"robot: {robot.source}")
        if design.IN_I is None:
            print(
                f"IN = {np.round(design.IN, 6).tolist()} kg m^2 ({actuators}): "
                f"estimator rho(I - M_r^-1 IN) <= {design.gamma:.4f} (stable below 1)"
            )
        else:
            print(
                f"IN_P = {np.round(design.IN, 6).tolist()} kg m^2, IN_I = {np.round(design.IN_I, 6).tolist()} "
                f"kg m^2/s ({actuators}): PIAFC estimator radius <= {design.gamma:.4f} "
                "(stable below 1)"
            )
        print(
            f"  certified for theta_1 in [{a1:g}, {b1:g}], theta_2 in [{a2:g}, {b2:g}] rad (between the "
            f"{design.grid[0]} x {design.grid[1]} grid corners too), payload 0-{design.payload_kg:g} kg, "
            f"inertia +/-{100 * design.inertia_error:g} %; the estimator only, not the full loop"
        )
        print(design.toml(), end="")
    if output is not None:
        write_bytes(output, design.toml().encode("utf-8"), overwrite=args.force)
        print(f"saved {output} (pass it as --config)")
    return 0
