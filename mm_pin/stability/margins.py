"""Poles, loop-at-a-time margins, disk margins and sensitivity peaks of a sampled closed loop.

On python-control's definitions, computed from one n x n frequency response of the loop
at the plant input over a dense grid up to Nyquist: each loop broken at one actuator input
with the others closed (its response the Schur complement of that one), its gain and phase
margins as ``control.stability_margins`` finds them on a response (:func:`frd_margins`, the
same spline and root finding, vectorised), the disk margins of ``control.disk_margins``
(the structured singular value by slycot's ``ab13md`` only where it can be largest:
:func:`disk_margins`), and the peaks of ``S = (I + L)^-1`` and ``T = I - S``. Delay margins
are ``phase margin / gain crossover frequency``, minimised over all gain crossovers; the
gain interval of each loop comes from the closed-loop poles.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import control
import numpy as np
from numpy.typing import NDArray
from scipy import interpolate, optimize
from slycot import ab13md

from mm_pin.stability.linearise import ClosedLoopModel
from mm_pin.stability.poles import count_poles, structural
from mm_pin.validation import FloatArray

#: Least relative amount by which slycot's ``ab13md`` (an upper bound on mu, from its own
#: D-scaling optimisation) is taken to exceed another upper bound: measured up to 4.7e-7 above
#: the largest singular value on the packaged robot's loops. A frequency is skipped only when
#: its bound, raised by this slack, is below the largest mu found; the slack grows to ten times
#: the largest excess ab13md shows over the bounds during the search. The disk margin is then
#: python-control's on the whole grid to within ab13md's own accuracy.
MU_SLACK = 1e-6

ComplexArray = NDArray[np.complex128]


@dataclass(frozen=True)
class LoopMargins:
    """Classical margins of one loop broken at an actuator input, the others closed.

    Attributes
    ----------
    actuator : str
        Where the loop is broken.
    gain_margin : float
        Factor by which the loop gain may grow (inf when no phase crossover).
    gain_margin_dB : float
        The same in dB.
    phase_margin_deg : float
        In degrees (inf when no gain crossover).
    delay_margin_s : float
        Extra delay the loop tolerates, in [s]: the smallest ``(phase margin at a gain
        crossover, wrapped to [0, 2 pi)) / crossover frequency`` over all crossovers.
    crossover_gain_rad_s : float
        Gain crossover frequency in [rad/s].
    crossover_phase_rad_s : float
        Phase crossover frequency in [rad/s].
    stability_margin : float
        Smallest distance of the Nyquist curve to -1 on the frequency grid.
    gain_interval : tuple of float
        ``(k_low, k_high)``: the closed loop stays stable while actuator ``i``'s command
        is scaled by any k in this interval (found from the closed-loop poles, so it is
        right even where the broken loop is itself unstable and the classical margins
        above are hard to read).
    open_loop_unstable_poles : int
        Poles of the broken loop with ``|z| > 1 + POLE_TOL`` (:mod:`mm_pin.stability.poles`).
    open_loop_marginal_poles : int
        Poles of the broken loop within ``POLE_TOL`` of the unit circle (the platform's
        pose integrators at z = 1 among them): on neither side, since round-off can put
        them on either.
    """

    actuator: str
    gain_margin: float
    gain_margin_dB: float
    phase_margin_deg: float
    delay_margin_s: float
    crossover_gain_rad_s: float
    crossover_phase_rad_s: float
    stability_margin: float
    gain_interval: tuple[float, float]
    open_loop_unstable_poles: int
    open_loop_marginal_poles: int


@dataclass(frozen=True)
class StabilityReport:
    """Everything the analysis says about one closed loop (SI units, plain floats).

    ``verdict`` is ``"stable"`` (every pole but the structural ones at z = 1 inside
    ``|z| < 1 - POLE_TOL``), ``"marginal"`` (the largest of them within ``POLE_TOL`` of the
    unit circle: round-off decides its side, so no margin is claimed) or ``"unstable"``;
    ``stable`` is ``verdict == "stable"``. ``spectral_radius`` is the largest ``|z|`` of the
    non-structural poles; ``marginal_poles`` counts the poles within ``POLE_TOL`` of the
    circle (the structural ones at z = 1 among them) and ``unstable_poles`` those beyond
    it (:mod:`mm_pin.stability.poles`). Rates are ``-Re(ln z)/Ts`` in [rad/s].
    ``disk_gain_margin`` is a factor k (all loop gains may change within [1/k, k] at once),
    ``disk_gain_margin_dB`` the same in dB (python-control's unit); ``disk_margin`` is the
    disk size alpha.
    """

    law: str
    stable: bool
    verdict: str
    spectral_radius: float
    marginal_poles: int
    unstable_poles: int
    slowest_rate_rad_s: float
    fastest_rate_rad_s: float
    min_damping: float
    loops: tuple[LoopMargins, ...]
    disk_margin: float
    disk_gain_margin: float
    disk_gain_margin_dB: float
    disk_phase_margin_deg: float
    sensitivity_peak: float
    complementary_peak: float

    @property
    def critical_loop(self) -> LoopMargins:
        """The loop with the smallest stability margin."""
        return min(self.loops, key=lambda m: m.stability_margin)

    def as_dict(self) -> dict[str, object]:
        """A JSON-ready record."""

        def clean(value: object) -> object:
            if isinstance(value, float) and not np.isfinite(value):
                return None if np.isnan(value) else ("inf" if value > 0 else "-inf")
            return value

        out = {k: clean(v) for k, v in asdict(self).items() if k != "loops"}
        out["loops"] = [{k: clean(v) for k, v in asdict(m).items()} for m in self.loops]
        out["critical_loop"] = self.critical_loop.actuator
        return out


def continuous_rates(poles: NDArray[np.complex128] | FloatArray, Ts: float) -> NDArray[np.complex128]:
    """Equivalent continuous poles ``s = ln(z) / Ts`` (complex), dropping z = 0."""
    z = np.asarray(poles, dtype=complex)
    z = z[np.abs(z) > 1e-12]
    return np.log(z) / Ts


def loop_at(model: ClosedLoopModel, i: int) -> control.StateSpace:
    """SISO loop broken at actuator ``i``'s input, the other loops closed."""
    L = model.open_loop
    A, B, C = np.asarray(L.A), np.asarray(L.B), np.asarray(L.C)
    others = [j for j in range(B.shape[1]) if j != i]
    A_i = A - B[:, others] @ C[others]  # close u_j = -(-tau_cmd_j): u = -L u for j != i
    return control.ss(A_i, B[:, [i]], C[[i]], np.zeros((1, 1)), dt=model.Ts)


def gain_interval(model: ClosedLoopModel, i: int, k_max: float = 1e3, tol: float = 1e-4) -> tuple[float, float]:
    """Interval of scalings k of actuator ``i``'s command keeping the closed loop stable.

    Returns ``(nan, nan)`` when the nominal loop (k = 1) is unstable.
    """
    L = model.open_loop
    A, B, C = np.asarray(L.A), np.asarray(L.B), np.asarray(L.C)
    others = [j for j in range(B.shape[1]) if j != i]
    A_i = A - B[:, others] @ C[others]

    # The edges are where a pole crosses the unit circle: found by bisection on |z| < 1 itself
    # (a band of POLE_TOL would move the edge by dk = POLE_TOL / (d|z|/dk), 0.6 % at the
    # lower edge of the packaged robot's wheel loops, where the crossing is slow).
    def stable(k: float) -> bool:
        z = np.linalg.eigvals(A_i - k * np.outer(B[:, i], C[i]))
        return bool(np.abs(z[~structural(z)]).max(initial=0.0) < 1.0)

    if not stable(1.0):
        return (float("nan"), float("nan"))

    def edge(lo: float, hi: float) -> float:  # stable at lo, unstable at hi (geometric bisection)
        while abs(np.log(hi / lo)) > tol:
            mid = np.sqrt(lo * hi)
            lo, hi = (mid, hi) if stable(mid) else (lo, mid)
        return float(lo)

    high, k = float("inf"), 1.0
    while k < k_max:
        if not stable(k * 1.5):
            high = edge(k, k * 1.5)
            break
        k *= 1.5
    low, k = 0.0, 1.0
    while k > 1.0 / k_max:
        if not stable(k / 1.5):
            low = _lower_edge(stable, k / 1.5, k, tol)
            break
        k /= 1.5
    return (low, high)


def _lower_edge(stable: Callable[[float], bool], lo: float, hi: float, tol: float) -> float:
    """Smallest stable k in (lo, hi] given unstable at lo, stable at hi."""
    while abs(np.log(hi / lo)) > tol:
        mid = np.sqrt(lo * hi)
        lo, hi = (lo, mid) if stable(mid) else (mid, hi)
    return float(hi)


def _delay_margin(L_w: ComplexArray, omega: FloatArray) -> float:
    """Smallest delay that rotates a gain crossover of L onto -1, in [s] (inf if none)."""
    mag = np.abs(L_w)
    crossings = np.flatnonzero(np.diff(np.sign(mag - 1.0)) != 0)
    best = float("inf")
    for j in crossings:
        # Interpolate the crossover in log-frequency.
        m0, m1 = np.log(mag[j]), np.log(mag[j + 1])
        frac = m0 / (m0 - m1) if m0 != m1 else 0.0
        w = float(np.exp(np.log(omega[j]) + frac * (np.log(omega[j + 1]) - np.log(omega[j]))))
        phase = np.angle(L_w[j]) + frac * np.angle(L_w[j + 1] / L_w[j])
        margin = (phase + np.pi) % (2 * np.pi)  # extra lag that brings L onto -1
        best = min(best, margin / w)
    return best


def open_loop_response(model: ClosedLoopModel, omega: FloatArray) -> ComplexArray:
    """``L(e^{j omega Ts})`` of the loop at the plant input, shape (n_omega, n, n)."""
    response = control.frequency_response(model.open_loop, omega)
    return np.moveaxis(np.asarray(response.frdata), -1, 0)


def loop_response(L_jw: ComplexArray, i: int) -> ComplexArray:
    """Response of the loop broken at actuator ``i``'s input, the others closed, shape (n_omega,).

    The Schur complement ``L_ii - L_io (I + L_oo)^-1 L_oi`` of the n x n response ``L_jw``
    (n_omega, n, n): the frequency response of :func:`loop_at` ``(model, i)``.
    """
    others = [j for j in range(L_jw.shape[1]) if j != i]
    L_oo = L_jw[:, others][:, :, others]
    closed = np.linalg.solve(np.eye(len(others)) + L_oo, L_jw[:, others, i][..., None])[..., 0]
    return L_jw[:, i, i] - np.einsum("wj,wj->w", L_jw[:, i, others], closed)


def frd_margins(L_w: ComplexArray, omega: FloatArray) -> tuple[float, float, float, float]:
    """Gain margin, phase margin [deg], phase and gain crossover [rad/s] of a SISO response.

    ``control.stability_margins`` on ``control.FRD(L_w, omega)``, the same numbers, with its
    per-frequency Python loop vectorised: a smoothing-free cubic spline through the real and
    imaginary parts (weights ``1 / (|L| + 0.001)``), crossings of ``angle(-L) = 0`` (with
    ``Re L <= 0``) and of ``|L| = 1`` located on the grid and refined by Brent's method on the
    spline. Of several crossings, the gain margin closest to 1 (in log) and the phase margin
    closest to 0 are returned; inf (and a NaN frequency) when there is none.

    Parameters
    ----------
    L_w : ndarray, shape (n_omega,)
        The loop's frequency response.
    omega : ndarray, shape (n_omega,)
        Increasing frequencies in [rad/s].
    """
    degree = 3 if omega.size > 3 else omega.size - 1
    tck, _ = interpolate.splprep([L_w.real, L_w.imag], u=omega, w=1.0 / (np.abs(L_w) + 0.001), s=0.0, k=degree)

    def at(w: Any) -> Any:
        re, im = interpolate.splev(w, tck)
        return np.asarray(re) + 1j * np.asarray(im)

    def arg(w: float) -> float:
        return float(np.angle(-at(w)))

    def mod(w: float) -> float:
        return float(np.abs(at(w)) - 1.0)

    grid = at(omega)
    idx = np.flatnonzero(np.diff(np.sign(np.angle(-grid))))
    idx = idx[grid[idx].real <= 0]
    w_180 = np.array([optimize.brentq(arg, omega[k], omega[k + 1]) for k in idx])
    idx = np.flatnonzero(np.diff(np.sign(np.abs(grid) - 1.0)))
    w_c = np.array([optimize.brentq(mod, omega[k], omega[k + 1]) for k in idx])
    with np.errstate(all="ignore"):  # |L| = 0 gives an infinite margin
        GM = 1.0 / np.abs(at(w_180)) if w_180.size else np.zeros(0)
    PM = np.remainder(np.angle(at(w_c), deg=True), 360.0) - 180.0 if w_c.size else np.zeros(0)
    gm, w_pc = float("inf"), float("nan")
    if GM.size and not np.isinf(GM).all():
        with np.errstate(all="ignore"):
            k = int(np.flatnonzero(np.abs(np.log(GM)) == np.min(np.abs(np.log(GM))))[0])
        gm, w_pc = float(GM[k]), float(w_180[k])
    pm, w_gc = float("inf"), float("nan")
    if PM.size:
        k = int(np.flatnonzero(np.abs(PM) == np.min(np.abs(PM)))[0])
        pm, w_gc = float(PM[k]), float(w_c[k])
    return gm, pm, w_pc, w_gc


def mu_upper_bound(M: ComplexArray) -> FloatArray:
    """An upper bound on mu (complex scalar blocks) of each ``M[k]``, shape (n_omega,).

    ``mu(M) <= sigma_max(D M D^-1)`` for every positive diagonal D. Two are tried: D = I, and
    the Perron scaling of ``|M|`` (``d_i = sqrt(w_i / v_i)`` from its right and left Perron
    vectors v, w), which makes ``sigma_max(D M D^-1) <= rho(|M|)`` and is usually within a few
    per cent of mu; the smaller bound is returned. Any D gives a valid bound, so round-off in D
    costs tightness, never correctness.

    Parameters
    ----------
    M : ndarray, shape (n_omega, n, n)
        Complex matrices.
    """
    sigma = np.linalg.svd(M, compute_uv=False)[:, 0]
    A = np.abs(M)

    def perron(X: FloatArray) -> FloatArray:
        values, vectors = np.linalg.eig(X)
        top = np.argmax(values.real, axis=-1)
        v = np.abs(np.take_along_axis(vectors, top[:, None, None], axis=-1)[..., 0])
        return np.maximum(v, 1e-12 * v.max(axis=-1, keepdims=True) + 1e-300)

    d = np.sqrt(perron(np.swapaxes(A, -1, -2)) / perron(A))
    return np.asarray(np.fmin(sigma, scaled_sigma(M, d)), dtype=np.float64)


def scaled_sigma(M: ComplexArray, d: FloatArray) -> FloatArray:
    """``sigma_max(D M D^-1)`` of each ``M[k]`` (n_omega, n, n), ``D = diag(d)`` (d: (n,) or (n_omega, n)).

    The scaling is normalised and kept within 1e-8 of its largest entry, so that it is a
    positive diagonal (a valid bound) that cannot overflow; where it still gives a matrix
    that is not finite, the bound is inf (no information).
    """
    d = np.broadcast_to(np.asarray(d, dtype=float), M.shape[:-1])
    with np.errstate(divide="ignore", invalid="ignore"):
        d = np.clip(d / d.max(axis=-1, keepdims=True), 1e-8, 1.0)
        X = d[..., :, None] * M / d[..., None, :]
    out = np.full(M.shape[0], np.inf)
    finite = np.isfinite(X).all(axis=(-2, -1))
    if finite.any():
        out[finite] = np.linalg.svd(X[finite], compute_uv=False)[:, 0]
    return out


def disk_margins(model: ClosedLoopModel, S_jw: ComplexArray, omega: FloatArray) -> tuple[float, float, float]:
    """``control.disk_margins(model.open_loop, omega)``: disk margin, its gain [dB] and phase [deg] margins.

    The disk margin is ``1 / max_omega mu(S - I/2)`` (complex scalar blocks, skew 0). mu has
    an upper bound cheap for all frequencies at once (:func:`mu_upper_bound`): ``ab13md``
    (1-10 ms each) is called in order of decreasing bound, each call's optimal scaling
    tightens the bounds of the frequencies still open, and no more calls are made once the
    largest bound, raised by :data:`MU_SLACK`, is below the largest mu found, which therefore
    is the largest over the grid. python-control then gives all three margins at that
    frequency (its gain and phase margins increase with the disk margin below 2); a disk
    margin of 2 or more is left to python-control on the whole grid.

    Parameters
    ----------
    model : ClosedLoopModel
        The closed loop; ``model.open_loop`` is L at the plant input.
    S_jw : ndarray, shape (n_omega, n, n)
        Its sensitivity ``(I + L)^-1`` on ``omega`` (from :func:`open_loop_response`).
    omega : ndarray, shape (n_omega,)
        Increasing frequencies in [rad/s].
    """
    n = S_jw.shape[1]
    M: ComplexArray = np.asarray(S_jw - 0.5 * np.eye(n), dtype=np.complex128)
    bound = mu_upper_bound(M)
    blocks, complex_blocks = np.ones(n, dtype=int), np.full(n, 2, dtype=int)
    best_mu, k_best = -1.0, int(np.argmax(bound))
    slack = MU_SLACK
    open_ = np.ones(bound.size, dtype=bool)  # frequencies not yet evaluated
    while open_.any():
        k = int(np.argmax(np.where(open_, bound, -np.inf)))
        if bound[k] * (1.0 + slack) < best_mu:
            break
        mu_k, d = ab13md(M[k], blocks, complex_blocks)[:2]
        mu_k = float(mu_k)
        open_[k] = False
        if bound[k] > 0:  # ab13md's own excess over a valid bound: the slack grows to ten times the largest seen
            slack = max(slack, 10.0 * (mu_k / bound[k] - 1.0))
        if mu_k > best_mu:
            best_mu, k_best = mu_k, k
        # This frequency's optimal scaling (ab13md's D: mu ~ sigma_max(D M D^-1)) bounds its neighbours
        # tightly, mu being smooth in omega.
        near = np.flatnonzero(open_ & (bound * (1.0 + slack) >= best_mu))
        if near.size:
            bound[near] = np.fmin(bound[near], scaled_sigma(M[near], np.asarray(d, dtype=float)))
    grid = omega if best_mu <= 0.5 else omega[[k_best]]
    dm, dgm, dpm = control.disk_margins(model.open_loop, grid)
    return float(dm), float(dgm), float(dpm)


def frequency_grid(Ts: float, n: int = 800) -> FloatArray:
    """Frequencies in [rad/s], logarithmic from 1e-3 rad/s to just below Nyquist."""
    return np.logspace(-3, np.log10(0.999 * np.pi / Ts), n)


def analyse(model: ClosedLoopModel, omega: FloatArray | None = None) -> StabilityReport:
    """Poles, per-loop margins, disk margins and sensitivity peaks of ``model``.

    A loop that is not stable (unstable or marginal) has no margin: every margin and peak is
    NaN (``stable`` False, its ``verdict`` and poles given); each loop's gain interval stays.
    """
    omega = frequency_grid(model.Ts) if omega is None else np.sort(np.asarray(omega, dtype=float))
    poles = model.poles()
    rho = model.growth_radius()
    counts = count_poles(poles)
    poles = poles[~structural(poles)]  # structural z = 1 modes say nothing of rates
    rates = continuous_rates(poles, model.Ts)
    real = -rates.real
    magnitude = np.abs(rates)
    damping = np.where(magnitude > 1e-12, real / np.where(magnitude > 0, magnitude, 1.0), 1.0)
    stable = model.is_stable()
    nan = float("nan")
    L_jw = open_loop_response(model, omega) if stable else None
    loops = []
    for i, name in enumerate(model.plant.layout.actuator_names):
        loop = loop_at(model, i)
        open_counts = count_poles(np.linalg.eigvals(np.asarray(loop.A)))
        gm = gm_dB = pm = delay = wgc = wpc = sm = nan  # no margin of a loop that is not stable (the CLI's "—")
        if L_jw is not None:
            # Margins from the frequency response on the dense grid: python-control's default
            # (polynomial) method finds spurious crossovers on these 20-30 state discrete loops.
            L_w = loop_response(L_jw, i)
            gm, pm, wpc, wgc = frd_margins(L_w, omega)
            sm = float(np.abs(1.0 + L_w).min())
            delay = float(_delay_margin(L_w, omega))
            gm_dB = float(20 * np.log10(gm)) if gm > 0 and np.isfinite(gm) else float("inf")
        loops.append(
            LoopMargins(
                actuator=name,
                gain_margin=gm,
                gain_margin_dB=gm_dB,
                phase_margin_deg=pm,
                delay_margin_s=delay,
                crossover_gain_rad_s=wgc,
                crossover_phase_rad_s=wpc,
                stability_margin=sm,
                gain_interval=gain_interval(model, i),
                open_loop_unstable_poles=open_counts.unstable,
                open_loop_marginal_poles=open_counts.marginal,
            )
        )
    dm = dgm = dpm = S_peak = T_peak = nan
    if L_jw is not None:
        eye = np.eye(L_jw.shape[1])
        S: ComplexArray = np.asarray(np.linalg.inv(eye + L_jw), dtype=np.complex128)
        dm, dgm, dpm = disk_margins(model, S, omega)
        S_peak = float(np.linalg.svd(S, compute_uv=False)[:, 0].max())
        T_peak = float(np.linalg.svd(eye - S, compute_uv=False)[:, 0].max())
    return StabilityReport(
        law=model.law,
        stable=stable,
        verdict=model.verdict(),
        spectral_radius=rho,
        marginal_poles=counts.marginal,
        unstable_poles=counts.unstable,
        slowest_rate_rad_s=float(real.min()) if real.size else float("nan"),
        fastest_rate_rad_s=float(real.max()) if real.size else float("nan"),
        min_damping=float(damping.min()) if damping.size else float("nan"),
        loops=tuple(loops),
        disk_margin=float(dm),
        disk_gain_margin=float(10.0 ** (float(dgm) / 20.0)) if stable else nan,  # python-control returns dB
        disk_gain_margin_dB=float(dgm),
        disk_phase_margin_deg=float(dpm),
        sensitivity_peak=S_peak,
        complementary_peak=T_peak,
    )


def margins_markdown(records: Sequence[dict[str, object]]) -> str:
    """A Markdown table of :func:`margins_table` records (critical loop's margins)."""
    lines = [
        "| law | gains | stable | max\\|z\\| | slowest rate [rad/s] | disk margin | disk GM (factor) | disk PM [deg] "
        "| \\|S\\|max | \\|T\\|max | critical loop | its gain interval | its PM [deg] | its delay margin [ms] |",
        "|" + "---|" * 14,
    ]
    notes = []
    for r in records:
        if r.get("verdict") == "no equilibrium":
            lines.append(f"| {r['law']} | {r['gains']} | no equilibrium |" + " — |" * 11)
            notes.append(f"{r['law']} ({r['gains']}): {r['reason']}")
            continue
        if not r["stable"]:
            radius = float(r["spectral_radius"])  # type: ignore[arg-type]
            shown = f"marginal | {radius:.9f}" if r.get("verdict") == "marginal" else f"**no** | {radius:.4g}"
            lines.append(f"| {r['law']} | {r['gains']} | {shown} |" + " — |" * 10)
            continue
        loops: list[dict[str, Any]] = r["loops"]  # type: ignore[assignment]
        loop = next(m for m in loops if m["actuator"] == r["critical_loop"])
        lo, hi = loop["gain_interval"]
        lines.append(
            f"| {r['law']} | {r['gains']} | yes | {r['spectral_radius']:.6f} | {r['slowest_rate_rad_s']:.3g} "
            f"| {r['disk_margin']:.3g} | {r['disk_gain_margin']:.3g} | {r['disk_phase_margin_deg']:.3g} "
            f"| {r['sensitivity_peak']:.3g} | {r['complementary_peak']:.3g} | {r['critical_loop']} "
            f"| [{lo:.3g}, {hi:.3g}] | {loop['phase_margin_deg']:.3g} | {1e3 * loop['delay_margin_s']:.3g} |"
        )
    return "\n".join(lines + [""] * bool(notes) + notes)
