"""When does PIAFC's integral term matter? RAC-AFC vs RAC-PIAFC under degraded conditions.

Runs both controllers (tuned gains) under the paper's vibration, without actuator limits, in conditions where the
AFC's estimate is imperfect, and writes a Markdown table (mean tip error after 5 s).

    python analysis/piafc_conditions.py [--out out/piafc] [--quick] [--force]
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

from mm_pin.experiments.compare import run_one
from mm_pin.experiments.scenarios import PAPER_SCENARIOS, TUNED_GAINS, GainSet
from mm_pin.model.robot import MobileManipulator
from mm_pin.sensors import SensorSpec


def conditions() -> list[tuple[str, dict, GainSet]]:
    g = TUNED_GAINS
    half_IN = dataclasses.replace(g, IN=0.5 * g.IN, IN_P=0.5 * g.IN_P, name="tuned-IN/2")
    big_I = dataclasses.replace(g, IN_I=10 * g.IN_I, name="tuned-10xIN_I")
    return [
        ("ideal sensors, Ts = 1 ms", {}, g),
        ("prototype sensors (noise, 12-bit current, 30 Hz filter)", {"sensors": SensorSpec.prototype()}, g),
        ("30 Hz filter only", {"sensors": SensorSpec(filter_cutoff_hz=30.0)}, g),
        ("Ts = 5 ms", {"Ts": 5e-3}, g),
        ("1 kg payload at the tip", {"payload_kg": 1.0}, g),
        ("IN at half the tuned value", {}, half_IN),
        ("IN_I x 10, prototype sensors", {"sensors": SensorSpec.prototype()}, big_I),
    ]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="out/piafc")
    parser.add_argument("--quick", action="store_true", help="4 s runs (for CI)")
    parser.add_argument("--force", action="store_true", help="overwrite the output table")
    args = parser.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    target = out / "piafc_conditions.md"
    if target.exists() and not args.force:
        raise SystemExit(f"{target} exists; pass --force to replace it")
    robot = MobileManipulator.from_urdf()
    base = dataclasses.replace(PAPER_SCENARIOS["vibration"], limits=False)  # the paper's runs, as the README's table
    if args.quick:
        base = dataclasses.replace(base, duration=4.0, settle=2.0)
    lines = [
        "| condition | RAC-AFC tip mean [mm] | RAC-PIAFC tip mean [mm] | PIAFC / AFC |",
        "|---|---|---|---|",
    ]
    for label, changes, gains in conditions():
        scenario = dataclasses.replace(base, **changes)
        a = run_one(robot, "rac-afc", scenario, gains=gains).metrics
        p = run_one(robot, "rac-piafc", scenario, gains=gains).metrics

        def fmt(m):
            return "diverged" if m.diverged else f"{1e3 * m.tip_error_mean_m:.4g}"

        ratio = "—" if a.diverged or p.diverged else f"{p.tip_error_mean_m / a.tip_error_mean_m:.3f}"
        lines.append(f"| {label} | {fmt(a)} | {fmt(p)} | {ratio} |")
        print(lines[-1], flush=True)
    target.write_text("Vibration scenario, mean tip error after the settling window.\n\n" + "\n".join(lines) + "\n")
    print(f"wrote {target}")


if __name__ == "__main__":
    main()
