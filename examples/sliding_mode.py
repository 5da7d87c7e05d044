"""A user's sliding-mode law, written through mm_pin's public law protocol (the README's example).

Task-space sliding surface ``sigma = e_dot + lam e`` (e = p_ref - p), a resolved
acceleration that drives it to zero with a boundary layer, and the computed-torque
model: ``tau = M_r nu_dot_ref + h_r``. The same ``step`` runs compiled (numba) and as
plain Python. Run it against RAC-PIAFC with
``mm-pin compare --controllers examples/sliding_mode.py:SlidingMode rac-piafc``.
"""

import numpy as np

import mm_pin as mp


def sliding_mode_step(t, y, mq, ref, x, p):
    lam, k, phi, w = p[0:5], p[5:10], p[10], p[11:16]
    J, nu = mp.task_jacobian(mq), y[7:11]
    e = ref[0:5] - mp.task_position(mq)
    e[2] = mp.wrap_angle(e[2])
    e_dot = ref[5:10] - mp.matvec(J, nu)
    s = e_dot + lam * e
    a = ref[10:15] + lam * e_dot + k * np.tanh(s / phi)
    nu_dot_ref = mp.weighted_resolution(J, w, a - mp.task_bias(mq))
    tau = mp.matvec(mp.reduced_inertia(mq), nu_dot_ref) + mp.reduced_bias(mq)
    return tau, x, np.concatenate((nu_dot_ref, s))


class SlidingMode(mp.Law):
    name = "sliding-mode"
    needs = frozenset({"task_position", "J", "Jdot_nu", "M_r", "h_r"})
    signal_sizes = {"nu_dot_ref": 4, "surface": 5}
    step = staticmethod(sliding_mode_step)

    def __init__(
        self,
        robot,
        reference,
        gains=None,
        Ts=None,
        lam=(8.0, 8.0, 0.0, 8.0, 8.0),
        k=(2.0, 2.0, 0.0, 2.0, 2.0),
        phi=0.02,
    ):
        self.model, self.reference = robot, reference
        self.lam, self.k, self.phi = np.asarray(lam, float), np.asarray(k, float), float(phi)

    def params(self):
        return np.concatenate((self.lam, self.k, [self.phi], [1.0, 1.0, 1.0, 1.0, 1.0]))
