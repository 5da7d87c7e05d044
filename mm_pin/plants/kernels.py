"""The rolling plant's hot path: reduced forward dynamics and one commutator-free RK4 step.

Used by :mod:`mm_pin.plants.rolling`. The arithmetic is that of the straightforward path
(:func:`mm_pin.model.dynamics.forward_dynamics` and the formulas in the rolling plant's
module docstring); only the number of NumPy/LAPACK calls is cut, because on a model this
small (the packaged robot: nv = 7, four actuators) their per-call overhead, not their
flops, is the cost. The results agree with the straightforward path to round-off (``tests/test_fastpath.py``
checks 1e-12). What is done, and why (``.notes/bench.md`` has the numbers):

* ``M_r = S^T (M S)`` and ``S^T h`` as plain ``ndarray.dot`` products with a contiguous
  copy of ``S^T`` (the ``@`` operator dispatches more slowly on these sizes);
* ``M_r nu_dot = rhs`` by LAPACK's ``dgesv`` called directly (LU with partial pivoting,
  the routine ``numpy.linalg.solve`` itself calls: for the same M_r, the same solution
  to the last bit), skipping ``numpy.linalg.solve``'s Python-side checks, which cost several
  times the factorisation. A Cholesky solve (``dposv``) is as fast but rounds
  differently: at ``|nu_dot| ~ 1e3`` rad/s^2 it departs from the LU solution by up to
  ~2e-12, too close to the 1e-12 agreement the tests require. If ``dgesv`` reports an
  exactly singular M_r (a state that has already gone wrong), ``numpy.linalg.solve`` is
  called instead, so such states behave exactly as before;
* in the RK4 step, each stage's generalized velocity ``S nu_k`` is computed once and
  serves both ``nonLinearEffects`` and the configuration increment; the velocity stage
  ``nu_4 = nu_2 + h (a_3 - a_1/2)`` is written in its equal form ``nu + h a_3``; the two
  final configuration increments and the velocity update, rewritten in terms of
  ``(nu, a_1, .., a_4)`` (see :class:`PlantKernel`), are one matrix-vector product with a
  constant matrix; and step sizes are 0-d arrays, which NumPy multiplies faster than
  Python floats.

The kernel keeps a snapshot of S and of the step; the rolling plant rebuilds it when its
step changes. :func:`solve` is ``numpy.linalg.solve`` for a small square system through
LAPACK's ``dgesv`` (with the same fallback as above).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from scipy.linalg.lapack import dgesv

from mm_pin.validation import FloatArray

_crba = pin.crba
_nle = pin.nonLinearEffects
_integrate = pin.integrate
_concatenate = np.concatenate
_solve = np.linalg.solve


def solve(a: FloatArray, b: FloatArray) -> FloatArray:
    """``numpy.linalg.solve(a, b)`` for one small system, through LAPACK's ``dgesv`` directly.

    The same LU with partial pivoting as NumPy's (the same solution to the last bit);
    when ``dgesv`` reports a singular matrix, ``numpy.linalg.solve`` is called, so such
    a matrix raises :class:`numpy.linalg.LinAlgError` exactly as before.
    """
    _, _, x, info = dgesv(a, b)
    if info:
        x = _solve(a, b)
    return x


class PlantKernel:
    """Forward dynamics and RK4 step of one model with basis ``S`` (nv, m) and step ``dt``.

    Parameters
    ----------
    model, data : pinocchio.Model, pinocchio.Data
        The model and the data the Pinocchio algorithms write into.
    S : ndarray, shape (nv, m)
        Constraint basis in Pinocchio's velocity order, ``v = S nu`` (copied).
    dt : float
        Plant step in [s].
    """

    __slots__ = ("S_source", "_K", "_S", "_ST", "_h", "_hh", "_hhS", "_nv", "data", "dt", "model")

    def __init__(self, model: pin.Model, data: pin.Data, S: FloatArray, dt: float) -> None:
        self.model = model
        self.data = data
        self.S_source = S
        self.dt = dt
        S = np.array(S, dtype=np.float64, order="C")
        nv, m = S.shape
        self._nv = nv
        self._S = S
        self._ST = np.ascontiguousarray(S.T)
        h = float(dt)
        # Step sizes as 0-d arrays: NumPy multiplies an array by a 0-d array faster than
        # by a Python float (no scalar conversion per call); the products are the same.
        self._h = np.array(h)
        self._hh = np.array(0.5 * h)
        self._hhS = (0.5 * h) * S
        # Final combination, applied to z = (nu, a_1, a_2, a_3, a_4). With the stages
        # nu_2 = nu + h/2 a_1, nu_3 = nu + h/2 a_2, nu_4 = nu + h a_3, the increments of the
        # simulator docstring's last formula are, exactly in real arithmetic,
        #   h/12 S (3 nu_1 + 2 nu_2 + 2 nu_3 - nu_4) = h/2 S nu + h^2/12 S (a_1 + a_2 - a_3),
        #   h/12 S (-nu_1 + 2 nu_2 + 2 nu_3 + 3 nu_4) = h/2 S nu + h^2/12 S (a_1 + a_2 + 3 a_3),
        #   h/6 (a_1 + 2 a_2 + 2 a_3 + a_4)                                        (for nu),
        # rows [0, nv), [nv, 2 nv) and [2 nv, 2 nv + m) of K.
        c = h * h / 12.0
        K = np.zeros((2 * nv + m, 5 * m))
        K[0:nv, 0:m] = K[nv : 2 * nv, 0:m] = (0.5 * h) * S
        for k, (c1, c2, c3) in enumerate(((1.0, 1.0, 1.0), (1.0, 1.0, 2.0), (-1.0, 3.0, 2.0), (0.0, 0.0, 1.0))):
            cols = slice((k + 1) * m, (k + 2) * m)
            K[0:nv, cols] = (c * c1) * S
            K[nv : 2 * nv, cols] = (c * c2) * S
            K[2 * nv :, cols] = (h / 6.0 * c3) * np.eye(m)
        self._K = K

    def matches(self, model: pin.Model, data: pin.Data, S: FloatArray, dt: float) -> bool:
        """True when this kernel was built for exactly these objects and step."""
        return self.model is model and self.data is data and self.S_source is S and self.dt == dt

    def accel(self, q_pin: FloatArray, nu: FloatArray, tau_total: FloatArray) -> tuple[FloatArray, FloatArray]:
        """nu_dot (m,) and M_r (m, m) at ``(q_pin, nu)`` under ``tau_total``."""
        model, data, S, ST = self.model, self.data, self._S, self._ST
        M_r = ST.dot(_crba(model, data, q_pin).dot(S))
        rhs = tau_total - ST.dot(_nle(model, data, q_pin, S.dot(nu)))
        _, _, nu_dot, info = dgesv(M_r, rhs)
        if info:
            nu_dot = _solve(M_r, rhs)
        return nu_dot, M_r

    def step(
        self, q_pin: FloatArray, nu: FloatArray, a1: FloatArray, tau_mid: FloatArray, tau_end: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        """One commutator-free RK4 step from ``(q_pin, nu)`` with first stage ``a1`` known.

        ``tau_mid`` is the total torque at the two middle stages, ``tau_end`` at the last.
        """
        model, data, S, ST = self.model, self.data, self._S, self._ST
        h, hh = self._h, self._hh
        nv = self._nv

        inc1 = self._hhS.dot(nu)  # h/2 S nu_1
        q2 = _integrate(model, q_pin, inc1)
        nu2 = nu + hh * a1
        v2 = S.dot(nu2)
        M_r = ST.dot(_crba(model, data, q2).dot(S))
        rhs = tau_mid - ST.dot(_nle(model, data, q2, v2))
        _, _, a2, info = dgesv(M_r, rhs)
        if info:
            a2 = _solve(M_r, rhs)

        q3 = _integrate(model, q_pin, hh * v2)
        nu3 = nu + hh * a2
        v3 = S.dot(nu3)
        M_r = ST.dot(_crba(model, data, q3).dot(S))
        rhs = tau_mid - ST.dot(_nle(model, data, q3, v3))
        _, _, a3, info = dgesv(M_r, rhs)
        if info:
            a3 = _solve(M_r, rhs)

        q4 = _integrate(model, q2, h * v3 - inc1)  # h S (nu_3 - nu_1 / 2)
        nu4 = nu + h * a3  # = nu_2 + h (a_3 - a_1 / 2)
        v4 = S.dot(nu4)
        M_r = ST.dot(_crba(model, data, q4).dot(S))
        rhs = tau_end - ST.dot(_nle(model, data, q4, v4))
        _, _, a4, info = dgesv(M_r, rhs)
        if info:
            a4 = _solve(M_r, rhs)

        w = self._K.dot(_concatenate((nu, a1, a2, a3, a4)))
        q_new = _integrate(model, _integrate(model, q_pin, w[:nv]), w[nv : 2 * nv])
        return q_new, nu + w[2 * nv :]
