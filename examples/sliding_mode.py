"""A user's sliding-mode law, written through mm_pin's public law protocol (the README's example).

Task-space sliding surface ``sigma = e_dot + lam e`` (e = p_ref - p), a resolved
acceleration that drives it to zero with a boundary layer, and the computed-torque
model: ``tau = M_r nu_dot_ref + h_r``. The step reads named views (``y.nu``, ``mq.J``,
``ref.position``, ``p.lam``) sized by the robot's layout, so the same source runs on the
packaged two-joint arm and on any other robot; it runs compiled (numba) and as plain
Python. Run it against RAC-PIAFC with
``mm-pin compare --controllers examples/sliding_mode.py:SlidingMode rac-piafc``.
"""

import numpy as np

import mm_pin as mp


def sliding_mode_step(t, y, mq, ref, x, p):
    J = mq.J
    e = mp.task_error(mq, ref, p.angle)
    e_dot = ref.velocity - mp.matvec(J, y.nu)
    s = e_dot + p.lam * e
    a = ref.acceleration + p.lam * e_dot + p.k * np.tanh(s / p.phi)
    nu_dot_ref = mp.weighted_resolution(J, p.w, a - mq.Jdot_nu)
    tau = mp.matvec(mq.M_r, nu_dot_ref) + mq.h_r
    return tau, x, np.concatenate((nu_dot_ref, s))


class SlidingMode(mp.Law):
    name = "sliding-mode"
    needs = frozenset({"task_position", "J", "Jdot_nu", "M_r", "h_r"})
    parameters = {"lam": "task", "k": "task", "phi": 1, "w": "task", "angle": "task"}
    signal_sizes = {"nu_dot_ref": "actuator", "surface": "task"}
    step = staticmethod(sliding_mode_step)

    def __init__(self, robot, reference, gains=None, Ts=None, lam=8.0, k=2.0, phi=0.02):
        self.model, self.reference = robot, reference
        task = robot.layout.task
        # The heading is left to the platform's nonholonomy: no surface of its own.
        heading = np.array([r == "phi" for r in task.rows])
        self.lam = np.where(heading, 0.0, lam)
        self.k = np.where(heading, 0.0, k)
        self.phi = float(phi)
        self.w = mp.RACGains.for_task(task).weights(task)
        self.angle = np.array(task.angles, dtype=float)

    def params(self):
        return {"lam": self.lam, "k": self.k, "phi": self.phi, "w": self.w, "angle": self.angle}
