"""Matplotlib figures of runs (headless Agg backend unless one is already chosen).

One function per figure; each returns the figure, scripts save it as PNG.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

import matplotlib

if matplotlib.get_backend().lower() not in ("agg", "module://matplotlib_inline.backend_inline"):
    matplotlib.use("Agg")

import control
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure

from mm_pin.experiments.metrics import TrackErrors
from mm_pin.experiments.support import load_history, logged_loads
from mm_pin.model.robot import MobileManipulator
from mm_pin.plants.loads import SupportLoads
from mm_pin.references.base import TaskReference
from mm_pin.sim.result import SimResult

if TYPE_CHECKING:
    from mm_pin.stability.along import MarginsAt  # pragma: no cover
    from mm_pin.stability.maps import StabilityMap


def track_error_figure(
    errors: Mapping[str, TrackErrors],
    title: str,
    point: str = "both",
    physical_until: Mapping[str, float] | None = None,
) -> Figure:
    """Track error vs time per controller (the paper's figs. 7-9), in [mm].

    Parameters
    ----------
    errors : mapping of label to TrackErrors
        One curve per controller.
    title : str
        Figure title.
    point : {"tip", "F", "both"}
        Which error to draw.
    physical_until : mapping of label to float, optional
        Each run's ``RunMetrics.physical_until_s``: its curve is dashed after that time, the
        rolling model's continuation of a trajectory no robot could make.
    """
    panels = ["tip", "F"] if point == "both" else [point]
    physical_until = {} if physical_until is None else physical_until
    fig, axes = plt.subplots(len(panels), 1, figsize=(8, 3.2 * len(panels)), sharex=True, squeeze=False)
    for ax, which in zip(axes[:, 0], panels, strict=True):
        dashed = False
        for i, (label, e) in enumerate(errors.items()):
            y = 1e3 * getattr(e, which)
            until = physical_until.get(label, float("inf"))
            if until < e.t[-1]:
                k = int(np.searchsorted(e.t, until, side="right"))  # solid through the last valid sample
                ax.plot(e.t[:k], y[:k], label=label, lw=1.0, color=f"C{i}")
                ax.plot(e.t[max(k - 1, 0) :], y[max(k - 1, 0) :], lw=1.0, ls="--", color=f"C{i}")
                dashed = True
            else:
                ax.plot(e.t, y, label=label, lw=1.0, color=f"C{i}")
        if dashed:
            ax.plot([], [], ls="--", color="0.4", lw=1.0, label="dashed: after the run's first invalid sample")
        ax.set_ylabel(f"{'tip E' if which == 'tip' else 'point F'} error [mm]")
        ax.set_yscale("log")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    axes[-1, 0].set_xlabel("time [s]")
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def path_figure(robot: MobileManipulator, runs: Mapping[str, SimResult], reference: TaskReference) -> Figure:
    """Paths of F and of the tip in the world plane against the reference (fig. 10)."""
    fig, ax = plt.subplots(figsize=(6, 6))
    t = next(iter(runs.values())).t
    ref = reference.path(t[::20])
    task = robot.layout.task
    F, E = [task.index("x_F"), task.index("y_F")], [task.index("x_E"), task.index("y_E")]
    ax.plot(ref[:, F[0]], ref[:, F[1]], "k--", lw=1, label="F reference")
    ax.plot(ref[:, E[0]], ref[:, E[1]], "k:", lw=1, label="tip reference")
    for label, run in runs.items():
        q = run.q[::20]
        F_path = np.array([robot.point_F(qi) for qi in q])
        E_path = np.array([robot.tip(qi) for qi in q])
        ax.plot(F_path[:, 0], F_path[:, 1], lw=1.2, label=f"F, {label}")
        ax.plot(E_path[:, 0], E_path[:, 1], lw=1.2, label=f"tip, {label}")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("Path taken (fig. 10)")
    fig.tight_layout()
    return fig


def _actuators(run: SimResult) -> list[str]:
    """The run's actuator names (its metadata's, or their indices)."""
    names = run.metadata.get("actuator_names")
    n = run.nu.shape[1]
    return list(names) if isinstance(names, list) and len(names) == n else [f"actuator {i}" for i in range(n)]


def _per_actuator_figure(
    t: np.ndarray, series: Mapping[str, tuple[np.ndarray, str]], title: str, names: Sequence[str]
) -> Figure:
    """Stacked panels, one per actuator; ``series`` maps a label to ((N, n) data, line style)."""
    fig, axes = plt.subplots(len(names), 1, figsize=(8, 2 * len(names)), sharex=True, squeeze=False)
    for i, ax in enumerate(axes[:, 0]):
        for label, (data, style) in series.items():
            ax.plot(t, data[:, i], lw=1, ls=style, label=label)
        ax.set_ylabel(f"{names[i]} [N m]")
        ax.grid(True, alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    axes[-1, 0].set_xlabel("time [s]")
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def torque_figure(run: SimResult, title: str = "Actuator torques") -> Figure:
    """Actuator torques and disturbance torques over time."""
    return _per_actuator_figure(run.t, {"tau": (run.tau, "-"), "tau_d": (run.tau_d, "-")}, title, _actuators(run))


def afc_estimate_figure(run: SimResult, title: str = "AFC estimate against the disturbance") -> Figure:
    """The AFC's Q_hat against -tau_d (what it must cancel), per actuator."""
    if "Q_hat" not in run.signals:
        raise KeyError("the run has no 'Q_hat' signal (not an AFC run)")
    series = {"Q_hat": (run.signals["Q_hat"], "-"), "-tau_d": (-run.tau_d, "--")}
    return _per_actuator_figure(run.t, series, title, _actuators(run))


def stability_map_figure(stability_map: StabilityMap, marks: Mapping[str, tuple[float, float]] | None = None) -> Figure:
    """A :class:`~mm_pin.stability.maps.StabilityMap`: its margin as colour, the boundary ``|z| = 1`` in red.

    ``marks`` maps a label (``"paper"``, ``"tuned"``) to a point (x, y) to mark.
    """
    fig, ax = plt.subplots(figsize=(7, 5))
    mesh = ax.pcolormesh(stability_map.x, stability_map.y, stability_map.margin, shading="auto", cmap="viridis")
    fig.colorbar(mesh, ax=ax, label="gain-scaling margin of the group (0: unstable)")
    if (stability_map.values < 1).any() and (stability_map.values >= 1).any():
        ax.contour(stability_map.x, stability_map.y, stability_map.values, levels=[1.0], colors="red", linewidths=1.5)
    for label, (x, y) in (marks or {}).items():
        ax.plot([x], [y], marker="*", ms=14, mec="k", mfc="w")
        ax.annotate(label, (x, y), textcoords="offset points", xytext=(6, 6))
    if np.all(stability_map.y > 0) and stability_map.y.max() / stability_map.y.min() > 20:
        ax.set_yscale("log")
    ax.set_xlabel(stability_map.x_label)
    ax.set_ylabel(stability_map.y_label)
    ax.set_title(stability_map.title)
    fig.tight_layout()
    return fig


def loop_figure(loop: control.StateSpace, omega: np.ndarray, title: str) -> Figure:
    """Bode magnitude/phase and Nyquist plot of a SISO loop (a python-control system)."""
    L = np.ravel(control.frequency_response(loop, omega).frdata)
    fig, axes = plt.subplots(1, 3, figsize=(13, 4))
    axes[0].semilogx(omega, 20 * np.log10(np.abs(L)))
    axes[0].axhline(0, color="k", lw=0.6)
    axes[0].set_xlabel("frequency [rad/s]")
    axes[0].set_ylabel("|L| [dB]")
    axes[1].semilogx(omega, np.degrees(np.unwrap(np.angle(L))))
    axes[1].set_xlabel("frequency [rad/s]")
    axes[1].set_ylabel("phase [deg]")
    axes[2].plot(L.real, L.imag, lw=1)
    axes[2].plot(L.real, -L.imag, lw=1, ls="--")
    axes[2].plot([-1], [0], "r+", ms=12)
    lim = 3.0
    axes[2].set_xlim(-lim, lim)
    axes[2].set_ylim(-lim, lim)
    axes[2].set_aspect("equal")
    axes[2].set_xlabel("Re L")
    axes[2].set_ylabel("Im L")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def margins_along_figure(
    rows: Sequence[MarginsAt], title: str = "Margins along the run", names: Sequence[str] | None = None
) -> Figure:
    """Disk margin, max|z| and the critical loop against time (:func:`mm_pin.stability.along.margins_along`)."""
    t = np.array([r.t for r in rows])
    fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    axes[0].plot(t, [r.disk_margin for r in rows], "o-")
    axes[0].set_ylabel("disk margin")
    axes[1].plot(t, [r.spectral_radius for r in rows], "o-")
    axes[1].axhline(1.0, color="r", lw=0.8)
    axes[1].set_ylabel("max |z|")
    names = list(names) if names is not None else sorted({r.critical_loop for r in rows if r.critical_loop})
    axes[2].plot(t, [names.index(r.critical_loop) if r.critical_loop in names else np.nan for r in rows], "s")
    axes[2].set_yticks(range(len(names)), names)
    axes[2].set_ylabel("critical loop")
    axes[2].set_xlabel("t [s]")
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def loads_figure(robot: MobileManipulator, runs: Mapping[str, SimResult], title: str, mu: float = 0.6) -> Figure:
    """Loads and validity against time, one line per run: least normal load, friction use, tip-over margin.

    Left the first 0.2 s (the paper's start lives there), right the whole run; grey where a
    run is not valid (a contact unloaded or a wheel beyond friction), for the first run.
    """
    fig, axes = plt.subplots(3, 2, figsize=(12, 8), sharex="col", gridspec_kw={"width_ratios": [1, 2]})
    rows = (("least normal load [N]", "N"), ("friction use |F_t| / (mu N)", "use"), ("tip-over margin [m]", "tip"))
    for i, (name, run) in enumerate(runs.items()):
        loads = SupportLoads(robot)
        every = len(run) < 2000 or logged_loads(loads, run)
        history = load_history(loads, run, mu=mu, stride=1 if every else 2)  # logged loads cost nothing
        series = {"N": history.N.min(axis=1), "use": history.friction_use.max(axis=1), "tip": history.tip_margin}
        for col, window in enumerate((history.t <= 0.2, np.ones_like(history.t, dtype=bool))):
            for row, (_, key) in enumerate(rows):
                ax = axes[row, col]
                ax.plot(history.t[window], series[key][window], lw=1, label=name, color=f"C{i}")
                if i == 0:
                    invalid = ~history.valid[window]
                    if invalid.any():
                        ax.fill_between(
                            history.t[window],
                            0,
                            1,
                            where=invalid,
                            transform=ax.get_xaxis_transform(),
                            color="0.85",
                            lw=0,
                            label="not valid" if row == 0 else None,
                        )
    for col in range(2):
        axes[0, col].axhline(0.0, color="k", lw=0.8)
        axes[1, col].axhline(1.0, color="C3", lw=0.8, ls="--")
        axes[1, col].set_yscale("log")
        axes[2, col].axhline(0.0, color="k", lw=0.8)
        axes[2, col].set_xlabel("t [s]")
    for row, (label, _) in enumerate(rows):
        axes[row, 0].set_ylabel(label)
    axes[0, 0].set_title("first 0.2 s")
    axes[0, 1].set_title("whole run")
    axes[0, 1].legend(fontsize=8, loc="lower right")
    fig.suptitle(title)
    fig.tight_layout()
    return fig
