"""The paper's IN sweep, simulated: divergence and tip error of RAC-PIAFC vs the fixed inertia IN per actuator group.

The paper (section 4) swept IN from 1.0 to 2.8 kg m^2 in steps of 0.1. Here each actuator
group's IN (= IN_P) is swept with :func:`mm_pin.experiments.sweep.sweep` while the other groups keep
the tuned values (scenarios.TUNED_GAINS; IN = (0.3, 0.3, 0.08, 0.01)), under the paper's
vibration, with the paper's gains otherwise:

* wheels (both): the paper's grid 1.0..2.8 step 0.1, and a finer 0.05..1.0 step 0.05
  around the tuned 0.3;
* joint 1: 0.01..0.30 step 0.01 (tuned 0.08); joint 2: 0.0025..0.06 step 0.0025 (tuned 0.01).

Each point is a full run (``--duration``, default 15 s, errors after 5 s) without the
drives' limits (``limits: False``: as the paper ran it, and as the linear bounds assume); a point
"diverges" when the simulator stops it (|nu| > 100 rad/s or an arm joint beyond its
URDF limit). The linear prediction of the README (stable iff every eigenvalue of
``M_r^-1 IN`` at the start lies in (0, 2)) is tabulated beside it.

Then each group's limit is compared like with like (``limits``): the simulated limit found
by bisection on full runs (to 0.5 %), against three linear bounds for the same law and gains,
each also by bisection:

* the estimator alone at the paper's start (eig(M_r^-1 IN) < 2 there: what the table's
  "linear" column shows);
* the full linear loop (RAC-PIAFC) held at rest at the paper's start;
* the full linear loop on the paper's circle, at its relative equilibrium, where the run
  settles (the linearisation the circle's margins use).

Writes ``in_sweep.md``, ``in_sweep.json``, ``in_sweep.png`` and ``in_limits.md`` to ``--out``.

    python analysis/in_sweep.py [--out out/in_sweep] [--workers 2] [--quick] [--speedup]

``--speedup`` runs the sweep once with 1 worker and once with ``--workers``, checks that
the rows are identical and reports both wall times.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from mm_pin.errors import MMPinError
from mm_pin.experiments.scenarios import TUNED_GAINS, paper_initial_state
from mm_pin.experiments.sweep import SweepTable, default_workers, simulate_point, timed_sweep
from mm_pin.model.robot import MobileManipulator
from mm_pin.viz.report import claim_output_dir

GROUPS = {"wheel": [0, 1], "joint1": [2], "joint2": [3]}
LABELS = {"wheel": "wheels (L and R)", "joint1": "joint 1", "joint2": "joint 2"}


def axes(quick: bool) -> dict[str, list[tuple[str, float]]]:
    """Per group, the swept IN values with the name of the grid they belong to."""
    if quick:
        return {
            "wheel": [("paper", 1.0), ("paper", 2.4), ("fine", 0.1), ("fine", 0.3), ("fine", 0.6)],
            "joint1": [("fine", 0.04), ("fine", 0.08), ("fine", 0.3)],
            "joint2": [("fine", 0.005), ("fine", 0.01), ("fine", 0.05)],
        }
    r = np.round
    return {
        "wheel": [("paper", float(v)) for v in r(np.arange(1.0, 2.801, 0.1), 4)]
        + [("fine", float(v)) for v in r(np.arange(0.05, 1.001, 0.05), 4)],
        "joint1": [("fine", float(v)) for v in r(np.arange(0.01, 0.301, 0.01), 4)],
        "joint2": [("fine", float(v)) for v in r(np.arange(0.0025, 0.0601, 0.0025), 5)],
    }


def points(quick: bool, duration: float, settle: float) -> list[dict]:
    out = []
    for group, values in axes(quick).items():
        for grid_name, value in values:
            out.append(
                {
                    "group": group,
                    "grid": grid_name,
                    f"IN_{group}": value,
                    "controller": "rac-piafc",
                    "disturbance": "vibration",
                    "duration": duration,
                    "settle": settle,
                    "limits": False,
                }
            )
    return out


def run_point(params: dict, seed: int) -> dict:
    """simulate_point without the two labels (group, grid), which it does not know."""
    sim_params = {k: v for k, v in params.items() if k not in ("group", "grid")}
    return simulate_point(sim_params, seed)


def predicted_stable(robot: MobileManipulator, group: str, value: float) -> tuple[bool, float]:
    """The linear prediction: every eig(M_r^-1 IN) in (0, 2) at the paper's start; and the largest."""
    q0, _ = paper_initial_state(robot)
    M_r, _ = robot.reduced_dynamics(q0, np.zeros(4))
    IN = np.array(TUNED_GAINS.IN, dtype=float)
    IN[GROUPS[group]] = value
    lam = np.linalg.eigvals(np.linalg.solve(M_r, np.diag(IN)))
    stable = bool(np.abs(lam.imag).max() < 1e-9 and lam.real.min() > 0 and lam.real.max() < 2)
    return stable, float(lam.real.max())


def markdown(table: SweepTable, robot: MobileManipulator) -> str:
    lines = []
    for group in GROUPS:
        rows = [r for r in table.rows if r["group"] == group]
        lines += [
            f"### {LABELS[group]} (tuned IN = {TUNED_GAINS.IN[GROUPS[group][0]]:g} kg m^2)",
            "",
            "| grid | IN [kg m^2] | max eig(M_r^-1 IN) | linear: stable | simulated | stopped at [s] "
            "| tip mean [mm] | tip max [mm] |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for r in rows:
            value = r[f"IN_{group}"]
            stable, lam = predicted_stable(robot, group, value)
            sim = "diverged" if r["diverged"] else "stable"
            stop = f"{r['t_end_s']:.3f}" if r["diverged"] else "—"
            mean = "—" if r["diverged"] else f"{1e3 * r['tip_error_mean_m']:.4g}"
            peak = "—" if r["diverged"] else f"{1e3 * r['tip_error_max_m']:.4g}"
            lines.append(
                f"| {r['grid']} | {value:g} | {lam:.3f} | {'yes' if stable else 'no'} | {sim} | {stop} "
                f"| {mean} | {peak} |"
            )
        lines.append("")
    return "\n".join(lines)


def linear_limit(robot: MobileManipulator, group: str, lo: float, hi: float) -> float | None:
    """The IN of ``group`` above which the linear prediction turns unstable (bisection), if below ``hi``."""

    def stable(value: float) -> bool:
        return predicted_stable(robot, group, value)[0]

    if not stable(lo) or stable(hi):
        return None
    return _bisect(stable, lo, hi, 1e-12)


def _gains_with(group: str, value: float):  # type: ignore[no-untyped-def]
    from dataclasses import replace

    IN = np.array(TUNED_GAINS.IN, dtype=float)
    IN[GROUPS[group]] = value
    return replace(TUNED_GAINS, IN=IN, IN_P=IN.copy())


def _bisect(stable, lo: float, hi: float, rel: float) -> float:  # type: ignore[no-untyped-def]
    """The boundary between a stable ``lo`` and an unstable ``hi``, to ``rel`` relative."""
    if not stable(lo) or stable(hi):
        raise SystemExit(f"in_sweep.py: the boundary is not bracketed by [{lo}, {hi}]")
    while hi - lo > rel * lo:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if stable(mid) else (lo, mid)
    return 0.5 * (lo + hi)


def limits(robot: MobileManipulator, duration: float, settle: float) -> list[dict]:
    """Per group: the simulated limit and the three linear ones (module docstring), in [kg m^2]."""
    from mm_pin.experiments.scenarios import make_controller, paper_reference
    from mm_pin.references import PointToPointReference
    from mm_pin.stability import linear_plant, operating_point
    from mm_pin.stability.linearise import stability_boundary

    q0, _ = paper_initial_state(robot)
    start = robot.task_position(q0)
    hold, circle = PointToPointReference(start, start, 1.0), paper_reference()

    def law(reference, group: str, value: float):  # type: ignore[no-untyped-def]
        return make_controller("rac-piafc", robot, reference, _gains_with(group, value), 1e-3)

    rows = []
    for group in GROUPS:
        tuned = float(TUNED_GAINS.IN[GROUPS[group][0]])

        def simulated(value: float, group: str = group) -> bool:
            params = {
                "group": group,
                "grid": "limit",
                f"IN_{group}": value,
                "duration": duration,
                "settle": settle,
                "limits": False,
            }
            return not run_point({**params, "controller": "rac-piafc", "disturbance": "vibration"}, 0)["diverged"]

        row = {"group": group, "tuned": tuned}
        row["simulated"] = _bisect(simulated, tuned, 20 * tuned, 0.005)
        row["estimator_at_start"] = linear_limit(robot, group, tuned, 20 * tuned)
        for key, reference in (("full_loop_at_start", hold), ("full_loop_on_circle", circle)):
            base = law(reference, group, tuned)
            plant = linear_plant(robot, operating_point(robot, reference, base))
            row[key] = stability_boundary(
                plant, lambda c, g=group, r=reference: law(r, g, c), tuned, 20 * tuned, tol=1e-4
            )
        rows.append(row)
    return rows


def limits_markdown(rows: list[dict]) -> str:
    lines = [
        "| group | tuned IN | simulated limit | estimator at the start | full loop at rest at the start "
        "| full loop on the circle |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        sim = r["simulated"]
        cells = [
            f"{r[k]:.4g} ({100 * (sim / r[k] - 1):+.1f} %)"
            for k in ("estimator_at_start", "full_loop_at_start", "full_loop_on_circle")
        ]
        lines.append(f"| {LABELS[r['group']]} | {r['tuned']:g} | {sim:.4g} | " + " | ".join(cells) + " |")
    lines.append("")
    lines.append("In brackets: the simulated limit relative to that linear bound.")
    return "\n".join(lines) + "\n"


def plot(table: SweepTable, robot: MobileManipulator, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import NullFormatter

    fig, axs = plt.subplots(1, 3, figsize=(13, 4))
    for ax, group in zip(axs, GROUPS, strict=True):
        rows = sorted((r for r in table.rows if r["group"] == group), key=lambda r: r[f"IN_{group}"])
        x = np.array([r[f"IN_{group}"] for r in rows])
        tip = np.array([1e3 * r["tip_error_mean_m"] for r in rows])
        div = np.array([r["diverged"] for r in rows], dtype=bool)
        ax.semilogy(x[~div], tip[~div], "o-", color="C0", label="stable: mean tip error")
        top = np.nanmax(tip[~div]) * 3 if (~div).any() else 1.0
        ax.plot(x[div], np.full(div.sum(), top), "x", color="C3", ms=8, label="diverged")
        tuned = TUNED_GAINS.IN[GROUPS[group][0]]
        ax.axvline(tuned, color="k", ls="--", lw=1, label=f"tuned {tuned:g}")
        limit = linear_limit(robot, group, tuned, float(x.max()))
        if limit is not None:
            ax.axvline(limit, color="C3", ls=":", lw=1, label=f"linear limit {limit:.3g}")
        ax.set_xscale("log")
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.set_xlabel(f"IN of {LABELS[group]} [kg m$^2$]")
        ax.set_ylabel("mean tip error after settling [mm]")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8, loc="center left")
    fig.suptitle("RAC-PIAFC under the paper's vibration: IN sweep per actuator group (others tuned)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out/in_sweep"))
    parser.add_argument("--force", action="store_true", help="overwrite results already in --out")
    parser.add_argument("--workers", type=int, default=default_workers(), help="worker processes (default: CPUs)")
    parser.add_argument("--quick", action="store_true", help="a few points, 1 s runs (for CI)")
    parser.add_argument("--duration", type=float, default=None, help="simulated seconds per point (default 15)")
    parser.add_argument("--speedup", action="store_true", help="also run with 1 worker and compare")
    args = parser.parse_args(argv)
    try:  # before any work: never overwrite without --force
        claim_output_dir(args.out, args.force)
    except MMPinError as exc:
        raise SystemExit(f"in_sweep.py: error: {exc}") from None
    duration = args.duration if args.duration is not None else (1.0 if args.quick else 15.0)
    settle = min(5.0, duration / 2)
    robot = MobileManipulator.from_urdf()
    items = points(args.quick, duration, settle)
    timing = timed_sweep(run_point, items, args.workers, speedup=args.speedup)
    table, wall = timing.table, timing.wall_s
    report = {"points": len(items), "workers": args.workers, "wall_s": wall, "duration_s": duration}
    if timing.wall_1_worker_s is not None:
        report.update(wall_1_worker_s=timing.wall_1_worker_s, speedup=timing.speedup, identical=True)
    text = [
        f"RAC-PIAFC, paper's vibration, {duration:g} s runs (errors after {settle:g} s); "
        f"{len(items)} points in {wall:.1f} s on {args.workers} worker(s).",
    ]
    if args.speedup:
        text.append(
            f"Same sweep on 1 worker: {report['wall_1_worker_s']:.1f} s; speed-up {report['speedup']:.2f}x, "
            "identical rows."
        )
    (args.out / "in_sweep.md").write_text("\n".join(text) + "\n\n" + markdown(table, robot), encoding="utf-8")
    (args.out / "in_sweep.json").write_text(
        json.dumps({"report": report, "rows": json.loads(table.to_json())}, indent=1) + "\n", encoding="utf-8"
    )
    plot(table, robot, args.out / "in_sweep.png")
    print("\n".join(text))
    if not args.quick:
        limit_text = limits_markdown(limits(robot, duration, settle))
        (args.out / "in_limits.md").write_text(limit_text, encoding="utf-8")
        print(limit_text)
    print(f"wrote {args.out / 'in_sweep.md'}, in_sweep.json, in_sweep.png")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
