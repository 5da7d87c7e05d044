"""One law's margins (``analyse``), warm: python-control on the whole grid against mm_pin's, side by side.

A plain script, not a test: the equality of the two is a test (``tests/test_stability.py``);
here it is also checked, on every model timed, and printed. For each robot (the packaged
one and the real robots of ``examples/``) and each law whose loop is stable at the task,
the closed loop is linearised once, then timed on the process's CPU clock (minimum over
``--repeats`` interleaved repeats of one call each):

* ``python-control``: what ``analyse`` did before: ``control.disk_margins`` on the n x n loop
  (slycot's ``ab13md`` at each of the 800 frequencies), and per loop broken at one actuator a
  state-space frequency response and ``control.stability_margins`` on it, plus the peaks of
  S and T frequency by frequency;
* ``mm_pin``: :func:`mm_pin.stability.margins.analyse` (one n x n response, the loops from it,
  ``ab13md`` only where mu can be largest, python-control's spline margins vectorised).

Both include the poles and the gain intervals, which are the same code.

    python bench/bench_margins.py [--json bench/results/margins-DATE.json] [--repeats 5]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

import control
import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from _protocol import environment, render, write_json  # noqa: E402
from bench_layouts import example_robots  # noqa: E402

import mm_pin as mp  # noqa: E402
from mm_pin.errors import NoEquilibriumError  # noqa: E402
from mm_pin.experiments.scenarios import TUNED_GAINS, default_gains, resolve_law, task_reference  # noqa: E402
from mm_pin.stability.linearise import ClosedLoopModel, closed_loop, linear_plant, operating_point  # noqa: E402
from mm_pin.stability.margins import analyse, frequency_grid, gain_interval, loop_at  # noqa: E402

LAWS = ("rac-afc", "rac-piafc", "computed-torque")
#: The fields compared, and the relative tolerance of the comparison.
FIELDS = ("disk_margin", "disk_gain_margin_dB", "disk_phase_margin_deg", "sensitivity_peak", "complementary_peak")
LOOP_FIELDS = ("gain_margin", "phase_margin_deg", "crossover_gain_rad_s", "crossover_phase_rad_s", "stability_margin")
RTOL = 1e-6


def python_control(model: ClosedLoopModel) -> dict[str, Any]:
    """The margins as python-control computes them on the whole grid (``analyse`` before it was made fast)."""
    omega = frequency_grid(model.Ts)
    model.poles()
    loops = []
    for i in range(len(model.plant.layout.actuator_names)):
        response = control.frequency_response(loop_at(model, i), omega)
        gm, pm, _, wpc, wgc, _ = control.stability_margins(response)
        L_w = np.ravel(response.frdata)
        loops.append(
            {
                "gain_margin": float(gm),
                "phase_margin_deg": float(pm),
                "crossover_gain_rad_s": float(wgc),
                "crossover_phase_rad_s": float(wpc),
                "stability_margin": float(np.abs(1.0 + L_w).min()),
                "gain_interval": gain_interval(model, i),
            }
        )
    dm, dgm, dpm = control.disk_margins(model.open_loop, omega)
    L_jw = np.moveaxis(np.asarray(control.frequency_response(model.open_loop, omega).frdata), -1, 0)
    eye = np.eye(L_jw.shape[1])
    S_peak = T_peak = 0.0
    for Lw in L_jw:
        S = np.linalg.inv(eye + Lw)
        S_peak = max(S_peak, float(np.linalg.svd(S, compute_uv=False)[0]))
        T_peak = max(T_peak, float(np.linalg.svd(eye - S, compute_uv=False)[0]))
    return {
        "disk_margin": float(dm),
        "disk_gain_margin_dB": float(dgm),
        "disk_phase_margin_deg": float(dpm),
        "sensitivity_peak": S_peak,
        "complementary_peak": T_peak,
        "loops": loops,
    }


def worst_difference(reference: dict[str, Any], model: ClosedLoopModel) -> float:
    """Largest relative difference of ``analyse(model)`` from ``reference`` over every compared field."""
    report = analyse(model)
    pairs = [(reference[k], getattr(report, k)) for k in FIELDS]
    for ref, loop in zip(reference["loops"], report.loops, strict=True):
        pairs += [(ref[k], getattr(loop, k)) for k in LOOP_FIELDS]
    worst = 0.0
    for a, b in pairs:
        if a == b:  # inf == inf included
            continue
        worst = max(worst, abs(a - b) / max(abs(a), 1e-300))
    return worst


def models() -> dict[str, ClosedLoopModel]:
    """Every stable loop of LAWS on the packaged robot (tuned gains) and the examples' robots (default gains)."""
    cases: list[tuple[str, mp.MobileManipulator, Any, Any]] = []
    packaged = mp.MobileManipulator.from_urdf()
    cases.append(("packaged", packaged, task_reference(packaged), TUNED_GAINS))
    for stem, (robot, config) in example_robots().items():
        assert config.task is not None
        cases.append((stem, robot, config.task.circle(robot), default_gains(robot)))
    out = {}
    for label, robot, reference, gains in cases:
        for name in LAWS:
            law = resolve_law(name, robot, reference, gains, 1e-3)
            try:
                point = operating_point(robot, reference, law)
            except NoEquilibriumError:
                continue
            model = closed_loop(linear_plant(robot, point), law, 1e-3)
            if model.is_stable():
                out[f"{label}: {name} ({robot.layout.n} loops)"] = model
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", type=Path, default=None, help="also write the numbers as JSON here")
    parser.add_argument("--repeats", type=int, default=5, help="interleaved repeats (default 5)")
    args = parser.parse_args()
    rows: list[tuple[str, str]] = []
    report: dict[str, dict[str, float]] = {}
    for label, model in models().items():
        reference = python_control(model)  # warm both paths
        difference = worst_difference(reference, model)
        best = {"python-control": float("inf"), "mm_pin": float("inf")}
        for _ in range(args.repeats):
            for key, fn in (("python-control", python_control), ("mm_pin", analyse)):
                t0 = time.process_time()
                fn(model)
                best[key] = min(best[key], time.process_time() - t0)
        report[label] = {
            "python_control_s": best["python-control"],
            "mm_pin_s": best["mm_pin"],
            "speed_up": best["python-control"] / best["mm_pin"],
            "worst_relative_difference": difference,
            "disk_margin": reference["disk_margin"],
        }
        rows.append(
            (
                label,
                f"python-control {best['python-control']:.3f} s   mm_pin {best['mm_pin']:.3f} s   "
                f"x{report[label]['speed_up']:.1f}   worst rel. difference {difference:.1e}",
            )
        )
    print(render(rows))
    write_json(
        args.json,
        {
            **environment(),
            "clock": "process CPU time, minimum over interleaved repeats",
            "repeats": args.repeats,
            "frequencies": int(frequency_grid(1e-3).size),
            "tolerance": RTOL,
            "models": report,
        },
    )
    return 0 if all(r["worst_relative_difference"] <= RTOL for r in report.values()) else 1


if __name__ == "__main__":
    raise SystemExit(main())
