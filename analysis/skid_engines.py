"""A skid in three engines: the slip plant, Drake (TAMSI, compliant point contact) and MuJoCo (convex soft contact).

    python analysis/skid_engines.py [--quick]

Constant wheel torques beyond friction from rest, the arm free: a spin (20, -20) N m and a
forward skid (20, 12) N m for 0.3 s (20 N m is 182 N at the rim, mu N about 63 N). Prints
Markdown tables:

1. the slip plant's own convergence in dt and how far its slips are above the law's
   regularisation ``mu N / k``;
2. Drake (``tests/drake_model.py``) against it per Drake step, with the observed order;
3. the forward skid's gap against Drake's contact stiffness, with the gap predicted from
   Hunt & Crossley's damping impulse (``tests.drake_model.damping_impulse``);
4. the friction regularisation: the slip stiffness k with Drake's stiction tolerance matched;
5. MuJoCo (``tests/mujoco_model.py``) on the spin per step and contact time constant: lost
   contacts, chassis height range, yaw, wheel normal force while in contact and on average;
6. what MuJoCo's skid follows: spins at growing slip speed, where its wheels' load and its yaw
   exceed the slip plant's alike, against its step and contact time constant; the friction
   coefficient; and MuJoCo's friction settings (cone, impratio, noslip, solreffriction).

Runs on one core in a few minutes (``--quick``: fewer rows).
"""

from __future__ import annotations

import argparse
import re
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import mm_pin as mp
from mm_pin.plants.slip import SlipModel, SlipPlant
from tests.test_actuators import ConstantTorque

SPIN = (20.0, -20.0)
FORWARD = (20.0, 12.0)
DURATION = 0.3  # s
GRID = 4e-4  # s: comparison times (the coarsest Drake step)
MU = 0.6


def ours(
    robot: mp.MobileManipulator,
    tau: tuple[float, float],
    dt: float,
    k: float = 1e5,
    duration: float = DURATION,
    mu: float = MU,
) -> mp.SimResult:
    """The slip plant's run of constant wheel torques ``tau`` [N m] from rest at step ``dt`` [s]."""
    law = ConstantTorque([*tau, 0.0, 0.0])
    model = SlipModel(stiffness=k, mu=mu)
    return mp.Simulator(SlipPlant(robot, model), dt=dt, Ts=dt).run(law, np.zeros(7), np.zeros(4), duration)


def sampled(run: mp.SimResult) -> tuple[np.ndarray, np.ndarray]:
    """``(x, y, yaw)`` (n, 3) and wheel rates (n, 2) of a slip-plant run at the comparison times."""
    step = round(GRID / (run.t[1] - run.t[0]))
    return run.q[::step, :3], run.nu[::step, :2]


def gaps(pose: np.ndarray, wheel: np.ndarray, ref: tuple[np.ndarray, np.ndarray]) -> tuple[float, float, float]:
    """Largest gaps over the run: position [m], yaw [rad], wheel rate [rad/s]."""
    return (
        float(np.hypot(*(pose[:, :2] - ref[0][:, :2]).T).max()),
        float(np.abs(pose[:, 2] - ref[0][:, 2]).max()),
        float(np.abs(wheel - ref[1]).max()),
    )


def table(header: list[str], rows: list[list[str]]) -> None:
    print("| " + " | ".join(header) + " |")
    print("|" + "---|" * len(header))
    for row in rows:
        print("| " + " | ".join(row) + " |")
    print()


def section_ours(robot: mp.MobileManipulator, refs: dict[tuple[float, float], mp.SimResult]) -> None:
    print("## 1. The slip plant's own convergence (k = 1e5 N s/m), against its run at dt = 10 us\n")
    rows = []
    for tau, ref in refs.items():
        eps = MU * ref.signals["N"][:, :2].min() / 1e5
        late = ref.t > 0.01
        slip = np.abs(ref.signals["slip"][late, 1:3]).min()
        for dt in (1e-4, 5e-5, 2.5e-5):
            xy, yaw, wheel = gaps(*sampled(ours(robot, tau, dt)), sampled(ref))
            rows.append([str(tau), f"{dt * 1e6:g}", f"{xy:.2e}", f"{yaw:.2e}", f"{wheel:.2e}", f"{slip / eps:.0f}"])
        end = ref.q[-1]
        print(f"{tau}: end x = {end[0]:.4f} m, y = {end[1]:.2e} m, yaw = {end[2]:.5f} rad, wheels {ref.nu[-1, :2]}")
    print()
    table(
        [
            "tau [N m]",
            "dt [us]",
            "xy gap [m]",
            "yaw gap [rad]",
            "wheel gap [rad/s]",
            "min slip / (mu N / k), t > 10 ms",
        ],
        rows,
    )


def section_drake(robot: mp.MobileManipulator, refs: dict[tuple[float, float], mp.SimResult], quick: bool) -> None:
    from tests.drake_model import DrakeContact, DrakeRobot, matched_stiction_tolerance

    vs = matched_stiction_tolerance(robot, 1e5)
    contact = DrakeContact(stiffness=1e6, stiction_tolerance=vs)
    print(
        f"## 2. Drake (TAMSI) against the slip plant at dt = 10 us: k = 1e6 N/m per contact, "
        f"d = {DrakeRobot.dissipation(robot, contact):.1f} s/m (slowest chassis mode critically damped), "
        f"v_s = {vs * 1e3:.2f} mm/s\n"
    )
    rows = []
    for tau, ref in refs.items():
        previous = None
        for dt in (4e-4, 2e-4, 1e-4, 5e-5):
            t0 = time.perf_counter()
            run = DrakeRobot(robot, dt, contact).run(tau, DURATION, every=round(GRID / dt))
            took = time.perf_counter() - t0
            g = gaps(run.pose, run.wheel, sampled(ref))
            order = (
                "—"
                if previous is None
                else " / ".join(f"{np.log2(p / c):.2f}" for p, c in zip(previous, g, strict=True))
            )
            previous = g
            rows.append(
                [
                    str(tau),
                    f"{dt * 1e6:g}",
                    f"{g[0]:.2e}",
                    f"{g[1]:.2e}",
                    f"{g[2]:.3g}",
                    order,
                    f"{np.ptp(run.z):.1e}",
                    f"{run.N.min():.1f}",
                    f"{took:.2f}",
                ]
            )
    table(
        [
            "tau [N m]",
            "Drake dt [us]",
            "xy gap [m]",
            "yaw gap [rad]",
            "wheel gap [rad/s]",
            "order (xy / yaw / wheel)",
            "z range [m]",
            "min N [N]",
            "run [s]",
        ],
        rows,
    )


def section_stiffness(robot: mp.MobileManipulator, ref: mp.SimResult, quick: bool) -> None:
    from tests.drake_model import DrakeContact, DrakeRobot, damping_impulse, matched_stiction_tolerance

    print("## 3. Forward skid: the gap against Drake's contact (Drake dt = 50 us), and the predicted damping loss\n")
    vs = matched_stiction_tolerance(robot, 1e5)
    mass = sum(inertia.mass for inertia in robot.model.inertias)
    N = ref.signals["N"]
    q_ref = sampled(ref)
    rows = []
    cases = [(1e6, 1.0), (4e6, 1.0)] if quick else [(2.5e5, 1.0), (1e6, 1.0), (4e6, 1.0), (1.6e7, 1.0)]
    cases += [] if quick else [(1e6, 0.5), (1e6, 0.2), (1e6, 0.05), (4e6, 2.0)]
    for k, zeta in cases:
        contact = DrakeContact(stiffness=k, damping_ratio=zeta, stiction_tolerance=vs)
        d = DrakeRobot.dissipation(robot, contact)
        run = DrakeRobot(robot, 5e-5, contact).run(FORWARD, DURATION, every=8)
        g = gaps(run.pose, run.wheel, q_ref)
        J = damping_impulse(robot, d, k, N[0], N[-1])
        predicted = MU * (J[0] + J[1]) / mass
        lag = run.pose[:, 0] - q_ref[0][:, 0]
        half = len(lag) // 2
        measured = (lag[-1] - lag[half]) / (run.t[-1] - run.t[half])
        rows.append(
            [
                f"{k:.2g}",
                f"{zeta:g}",
                f"{d:.3g}",
                f"{d / k:.2e}",
                f"{g[0]:.2e}",
                f"{g[2]:.3g}",
                f"{measured * 1e3:.3f}",
                f"{predicted * 1e3:.3f}",
                f"{np.ptp(run.z) * 1e6:.2f}",
            ]
        )
    table(
        [
            "k [N/m]",
            "zeta",
            "d [s/m]",
            "d/k [s/N]",
            "xy gap [m]",
            "wheel gap [rad/s]",
            "dv late, measured [mm/s]",
            "dv predicted [mm/s]",
            "z range [um]",
        ],
        rows,
    )


def section_regularisation(robot: mp.MobileManipulator, quick: bool) -> None:
    from tests.drake_model import DrakeContact, DrakeRobot, matched_stiction_tolerance

    print(
        "## 4. Friction regularisation: slip plant k (dt = 25 us) and Drake's matched v_s (k = 4e6 N/m, dt = 50 us)\n"
    )
    rows = []
    for tau in (SPIN, FORWARD):
        for ks in (1e4, 1e5) if quick else (1e4, 1e5, 1e6):
            vs = matched_stiction_tolerance(robot, ks)
            ref = sampled(ours(robot, tau, 2.5e-5, k=ks))
            run = DrakeRobot(robot, 5e-5, DrakeContact(stiffness=4e6, stiction_tolerance=vs)).run(
                tau, DURATION, every=8
            )
            g = gaps(run.pose, run.wheel, ref)
            rows.append([str(tau), f"{ks:.0e}", f"{vs * 1e3:.3g}", f"{g[0]:.2e}", f"{g[1]:.2e}", f"{g[2]:.3g}"])
    table(["tau [N m]", "slip k [N s/m]", "v_s [mm/s]", "xy gap [m]", "yaw gap [rad]", "wheel gap [rad/s]"], rows)


def mujoco_run(
    robot: mp.MobileManipulator,
    tau: tuple[float, float],
    duration: float,
    dt: float,
    tc: float = 2.0,
    mu: float = MU,
    edit: Callable[[str], str] | None = None,
) -> dict[str, float]:
    """MuJoCo's skid: settled 0.3 s, velocities zeroed, the torques for ``duration`` s; per-step statistics."""
    import mujoco

    from tests.mujoco_model import mjcf

    xml = mjcf(robot.urdf_xml, dt, mu=mu, tc=tc)
    if edit is not None:
        xml = edit(xml)
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    for _ in range(round(0.3 / dt)):
        mujoco.mj_step(model, data)
    data.qvel[:] = 0.0
    wheels = {model.body("wheel_left").id, model.body("wheel_right").id}
    left, right = model.joint("wheel_left_joint").dofadr[0], model.joint("wheel_right_joint").dofadr[0]
    n = round(duration / dt)
    lost, wheel_on, wheel_force, caster_force = 0, 0, 0.0, 0.0
    z = np.zeros(n)
    force = np.zeros(6)
    for k in range(n):
        data.qfrc_applied[:] = 0.0
        data.qfrc_applied[left], data.qfrc_applied[right] = tau
        mujoco.mj_step(model, data)
        z[k] = data.qpos[2]
        lost += data.ncon < 4
        for i in range(data.ncon):
            contact = data.contact[i]
            mujoco.mj_contactForce(model, data, i, force)
            if model.geom_bodyid[contact.geom1] in wheels or model.geom_bodyid[contact.geom2] in wheels:
                wheel_on += 1
                wheel_force += force[0]
            else:
                caster_force += force[0]
    w, x, y, qz = data.qpos[3:7]
    return {
        "lost": lost / n,
        "z_range": float(np.ptp(z)),
        "yaw": float(np.arctan2(2 * (w * qz + x * y), 1 - 2 * (y * y + qz * qz))),
        "wheel_N_contact": wheel_force / max(wheel_on, 1),
        "wheel_N_mean": wheel_force / n / 2,
        "caster_N_mean": caster_force / n / 2,
    }


def mujoco_row(label: str, m: dict[str, float], yaw_ours: float) -> list[str]:
    return [
        label,
        f"{100 * m['lost']:.1f}",
        f"{m['z_range'] * 1e3:.2f}",
        f"{m['yaw']:.4f}",
        f"{yaw_ours:.4f}",
        f"{m['wheel_N_contact']:.0f}",
        f"{m['wheel_N_mean']:.1f}",
        f"{m['caster_N_mean']:.1f}",
    ]


MJ_HEADER = [
    "case",
    "steps with < 4 contacts [%]",
    "z range [mm]",
    "yaw MuJoCo [rad]",
    "yaw ours [rad]",
    "wheel N in contact [N]",
    "wheel N, time mean [N]",
    "caster N, time mean [N]",
]


def _pairs(solreffriction: str, solref: float, mu: float = MU) -> Callable[[str], str]:
    """An MJCF edit: wheel-ground contact pairs with their own ``solreffriction`` (MuJoCo has it on pairs only)."""

    def edit(xml: str) -> str:
        names = iter(("wheel_left_geom", "wheel_right_geom"))
        xml = re.sub(
            r'<geom type="sphere" size="0.11"', lambda _: f'<geom name="{next(names)}" type="sphere" size="0.11"', xml
        )
        pairs = "".join(
            f'<pair geom1="{g}" geom2="ground" condim="3" friction="{mu} {mu} 0 0 0" '
            f'solref="{solref:g} 1" solimp="0.99 0.999 0.0001" solreffriction="{solreffriction}"/>'
            for g in ("wheel_left_geom", "wheel_right_geom")
        )
        return xml.replace("</worldbody>", f"</worldbody><contact>{pairs}</contact>")

    return edit


def section_mujoco(robot: mp.MobileManipulator, spin_ref: mp.SimResult, quick: bool) -> None:
    yaw_ours = float(spin_ref.q[-1, 2])
    print(f"## 5. MuJoCo on the spin {SPIN} N m, 0.3 s (the slip plant: yaw {yaw_ours:.4f} rad; W/4 = 105 N)\n")
    rows = []
    for dt in (2e-4, 1e-4) if quick else (2e-4, 1e-4, 5e-5):
        for tc in (2.0, 5.0, 20.0) if quick else (2.0, 5.0, 20.0, 50.0):
            rows.append(
                mujoco_row(f"dt {dt * 1e6:g} us, tc {tc:g} steps", mujoco_run(robot, SPIN, 0.3, dt, tc), yaw_ours)
            )
    table(MJ_HEADER, rows)

    print("## 6. What MuJoCo's skid follows: its own wheel loads (dt = 100 us unless said)\n")
    print(
        "Spins at torques just above friction (mu N r = 6.95 N m), 0.1 s. The excesses are MuJoCo's over the slip "
        "plant's: the wheels' time-mean normal force, and the yaw; in a skid the traction is mu N, so they match.\n"
    )
    rows = []
    header = ["case", "mean slip [m/s]", "wheel load excess [%]", "yaw excess [%]", "steps with < 4 contacts [%]"]
    runs = {}
    for tau in ((7.5, -7.5), (8.5, -8.5), (9.0, -9.0), (10.0, -10.0), (14.0, -14.0), SPIN):
        runs[tau] = ref = ours(robot, tau, 1e-5, duration=0.1)
        m = mujoco_run(robot, tau, 0.1, 1e-4)
        slip = np.abs(ref.signals["slip"][:, 1:3]).mean()
        load = float(ref.signals["N"][:, :2].mean())
        rows.append(
            [
                f"{tau} N m",
                f"{slip:.2f}",
                f"{100 * (m['wheel_N_mean'] / load - 1):+.1f}",
                f"{100 * (m['yaw'] / ref.q[-1, 2] - 1):+.1f}",
                f"{100 * m['lost']:.1f}",
            ]
        )
    table(header, rows)
    print("The same at 8.5 N m against MuJoCo's step and contact time constant:\n")
    rows = []
    ref = runs[(8.5, -8.5)]
    load = float(ref.signals["N"][:, :2].mean())
    for tc in (2.0, 5.0):
        for dt in (2e-4, 1e-4) if quick else (2e-4, 1e-4, 5e-5, 2.5e-5):
            m = mujoco_run(robot, (8.5, -8.5), 0.1, dt, tc)
            excess, load_excess = m["yaw"] / ref.q[-1, 2] - 1, m["wheel_N_mean"] / load - 1
            rows.append(
                [
                    f"dt {dt * 1e6:g} us, tc {tc:g} steps",
                    f"{100 * load_excess:+.2f}",
                    f"{100 * excess:+.2f}",
                    f"{100 * ((1 + excess) / (1 + load_excess) - 1):+.3f}",
                ]
            )
    table(["case", "wheel load excess [%]", "yaw excess [%]", "yaw / load ratio - 1 [%]"], rows)
    print("Friction coefficient (spin 20 N m, 0.3 s, tc = 2 steps):\n")
    rows = []
    for mu in (0.3, 0.6, 0.9):
        ref = ours(robot, SPIN, 2.5e-5, mu=mu)
        rows.append(mujoco_row(f"mu {mu:g}", mujoco_run(robot, SPIN, 0.3, 1e-4, mu=mu), float(ref.q[-1, 2])))
    table(MJ_HEADER, rows)
    print("MuJoCo's friction settings (spin 20 N m, 0.3 s, dt 100 us, tc = 2 steps unless said):\n")
    edits: list[tuple[str, Callable[[str], str], float]] = [
        ("as generated (elliptic, impratio 100)", lambda x: x, 2.0),
        ("impratio 1", lambda x: x.replace('impratio="100"', 'impratio="1"'), 2.0),
        ("pyramidal cone, impratio 1", lambda x: x.replace('cone="elliptic" impratio="100"', 'cone="pyramidal"'), 2.0),
        ("noslip_iterations 50", lambda x: x.replace('impratio="100"', 'impratio="100" noslip_iterations="50"'), 2.0),
        ("solreffriction 0.02 s (pairs)", _pairs("0.02 1", 2e-4), 2.0),
        ("solreffriction 0.2 s (pairs)", _pairs("0.2 1", 2e-4), 2.0),
        ("tc 50 steps + solreffriction 0.2 s", _pairs("0.2 1", 5e-3), 50.0),
    ]
    rows = [mujoco_row(label, mujoco_run(robot, SPIN, 0.3, 1e-4, tc, edit=edit), yaw_ours) for label, edit, tc in edits]
    table(MJ_HEADER, rows)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer rows")
    args = parser.parse_args()
    start = time.perf_counter()
    robot = mp.MobileManipulator.from_urdf()
    refs = {tau: ours(robot, tau, 1e-5) for tau in (SPIN, FORWARD)}
    section_ours(robot, refs)
    try:
        import pydrake  # noqa: F401
    except ImportError:
        print("(drake is not installed: pip install drake; sections 2-4 skipped)\n")
    else:
        section_drake(robot, refs, args.quick)
        section_stiffness(robot, refs[FORWARD], args.quick)
        section_regularisation(robot, args.quick)
    try:
        import mujoco  # noqa: F401
    except ImportError:
        print("(mujoco is not installed: sections 5-6 skipped)\n")
    else:
        section_mujoco(robot, refs[SPIN], args.quick)
    print(f"({time.perf_counter() - start:.0f} s)")


if __name__ == "__main__":
    main()
