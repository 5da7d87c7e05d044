"""Monte Carlo robustness: the distribution of the tip error per controller under random plant and disturbance.

Each sample (:func:`mm_pin.experiments.sweep.monte_carlo`, seeded) draws

* a payload at the tip of the plant, uniform 0..2 kg (the controllers keep the nominal model);
* an inertia error e, uniform -20 %..+20 %: the RAC family uses IN and IN_P scaled by
  (1 + e), computed torque a model with every inertia scaled by (1 + e)
  (``ComputedTorque(inertia_scale=1 + e)``);
* the phases of the paper's vibration on the four actuators, uniform 0..2 pi, added to the paper's.

The runs are the paper's, without the drives' limits (``limits: False``).

Every controller (rac, rac-afc, rac-piafc, computed-torque; tuned gains) runs on the same
samples (common random numbers), all points in one :func:`mm_pin.experiments.sweep.sweep`. Writes
``monte_carlo.md`` (per controller: median, 90th percentile and maximum of the mean tip
error after the settling window, divergences), ``monte_carlo.json`` and
``monte_carlo.png`` (box plot and tip error vs payload) to ``--out``.

    python analysis/monte_carlo.py [--n 100] [--seed 0] [--out out/monte_carlo] [--workers 2] [--quick] [--speedup]

``--speedup`` runs the sweep once with 1 worker and once with ``--workers``, checks that
the rows are identical and reports both wall times.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np

from mm_pin.errors import MMPinError
from mm_pin.experiments.sweep import SweepTable, default_workers, monte_carlo, simulate_point, timed_sweep
from mm_pin.viz.report import claim_output_dir

CONTROLLERS = ("rac", "rac-afc", "rac-piafc", "computed-torque")
PHASES = ("phase_wheel_left", "phase_wheel_right", "phase_joint1", "phase_joint2")


def samples(n: int, seed: int) -> list[dict]:
    two_pi = 2.0 * math.pi
    return monte_carlo(
        n,
        seed,
        payload_kg=(0.0, 2.0),
        inertia_error=(-0.2, 0.2),
        **{name: (0.0, two_pi) for name in PHASES},
    )


def points(draws: list[dict], duration: float, settle: float) -> list[dict]:
    return [
        {
            "sample": i,
            "controller": c,
            "disturbance": "vibration",
            "duration": duration,
            "settle": settle,
            "limits": False,
            **draw,
        }
        for c in CONTROLLERS
        for i, draw in enumerate(draws)
    ]


def run_point(params: dict, seed: int) -> dict:
    """simulate_point without the sample label."""
    return simulate_point({k: v for k, v in params.items() if k != "sample"}, seed)


def summary(table: SweepTable) -> str:
    lines = [
        "| controller | samples | diverged | tip mean error: median [mm] | 90th pct [mm] | max [mm] "
        "| mean [mm] | worst-case sample (payload kg, inertia error) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for c in CONTROLLERS:
        rows = [r for r in table.rows if r["controller"] == c]
        ok = [r for r in rows if not r["diverged"]]
        tip = np.array([1e3 * r["tip_error_mean_m"] for r in ok])
        if tip.size:
            worst = max(ok, key=lambda r: r["tip_error_mean_m"])
            stats = (
                f"{np.median(tip):.4g} | {np.percentile(tip, 90):.4g} | {tip.max():.4g} | {tip.mean():.4g} "
                f"| {worst['payload_kg']:.2f}, {worst['inertia_error']:+.3f}"
            )
        else:
            stats = "— | — | — | — | —"
        lines.append(f"| {c} | {len(rows)} | {len(rows) - len(ok)} | {stats} |")
    return "\n".join(lines)


def plot(table: SweepTable, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 4.5))
    data, labels = [], []
    for k, c in enumerate(CONTROLLERS):
        ok = [r for r in table.rows if r["controller"] == c and not r["diverged"]]
        tip = np.array([1e3 * r["tip_error_mean_m"] for r in ok])
        data.append(tip if tip.size else np.array([np.nan]))
        labels.append(f"{c}\n({len(ok)} stable)")
        marker = "osx+"[k]
        face = {"facecolors": "none", "edgecolors": f"C{k}"} if marker in "os" else {"color": f"C{k}"}
        ax2.scatter([r["payload_kg"] for r in ok], tip, s=22, marker=marker, label=c, **face)
    ax1.boxplot(data, tick_labels=labels, whis=(0, 100))
    ax1.set_yscale("log")
    ax1.set_ylabel("mean tip error after settling [mm]")
    ax1.set_title("distribution over the samples (whiskers: min..max)")
    ax1.grid(True, which="both", axis="y", alpha=0.3)
    ax2.set_yscale("log")
    ax2.set_xlabel("payload at the tip [kg]")
    ax2.set_ylabel("mean tip error after settling [mm]")
    ax2.set_title("vs payload (inertia error and phases random)")
    ax2.grid(True, which="both", alpha=0.3)
    ax2.legend(fontsize=8)
    fig.suptitle("Monte Carlo: payload 0-2 kg, inertia error +-20 %, random vibration phases")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=None, help="samples (default 100; 2 with --quick)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("out/monte_carlo"))
    parser.add_argument("--force", action="store_true", help="overwrite results already in --out")
    parser.add_argument("--workers", type=int, default=default_workers(), help="worker processes (default: CPUs)")
    parser.add_argument("--quick", action="store_true", help="2 samples, 1 s runs (for CI)")
    parser.add_argument("--duration", type=float, default=None, help="simulated seconds per run (default 10)")
    parser.add_argument("--speedup", action="store_true", help="also run with 1 worker and compare")
    args = parser.parse_args(argv)
    n = args.n if args.n is not None else (2 if args.quick else 100)
    try:  # before any work: never overwrite without --force
        claim_output_dir(args.out, args.force)
    except MMPinError as exc:
        raise SystemExit(f"monte_carlo.py: error: {exc}") from None
    duration = args.duration if args.duration is not None else (1.0 if args.quick else 10.0)
    settle = min(5.0, duration / 2)
    items = points(samples(n, args.seed), duration, settle)
    timing = timed_sweep(run_point, items, args.workers, speedup=args.speedup)
    table, wall = timing.table, timing.wall_s
    report = {"samples": n, "runs": len(items), "workers": args.workers, "wall_s": wall, "duration_s": duration}
    if timing.wall_1_worker_s is not None:
        report.update(wall_1_worker_s=timing.wall_1_worker_s, speedup=timing.speedup, identical=True)
    head = [
        f"{n} samples (seed {args.seed}) x {len(CONTROLLERS)} controllers, paper's vibration with random phases, "
        f"{duration:g} s runs (errors after {settle:g} s); {len(items)} runs in {wall:.1f} s on "
        f"{args.workers} worker(s).",
    ]
    if args.speedup:
        head.append(
            f"Same sweep on 1 worker: {report['wall_1_worker_s']:.1f} s; speed-up {report['speedup']:.2f}x, "
            "identical rows."
        )
    text = "\n".join(head) + "\n\n" + summary(table) + "\n"
    (args.out / "monte_carlo.md").write_text(text, encoding="utf-8")
    (args.out / "monte_carlo.json").write_text(
        json.dumps({"report": report, "rows": json.loads(table.to_json())}, indent=1) + "\n", encoding="utf-8"
    )
    plot(table, args.out / "monte_carlo.png")
    print(text)
    print(f"wrote {args.out / 'monte_carlo.md'}, monte_carlo.json, monte_carlo.png")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
