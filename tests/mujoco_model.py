"""An MJCF of a mm_pin URDF for MuJoCo, generated from the URDF (a test helper: the second engine's model).

Read with yourdfpy: every link's inertial, every joint's origin and axis. The platform gets
a free joint at axle height on a ground plane. The wheels are spheres of the wheel radius:
one contact point under the axle, the thinnest wheel there is. The URDF's 5 cm cylinders
touch the ground at both rims and scrub. The casters are frictionless spheres, and the
chassis and the arm do not collide.

Contact settings, after the rolling match of issue 13: an elliptic cone with impratio 100,
a contact time constant of ``tc`` steps, tight solimp, implicitfast.
"""

from __future__ import annotations

import io

import numpy as np
import yourdfpy


def _numbers(values) -> str:  # type: ignore[no-untyped-def]
    return " ".join(f"{float(x):.12g}" for x in values)


def mjcf(urdf_text: str, dt: float, *, mu: float = 0.6, tc: float = 2.0) -> str:
    """The MJCF text of the robot in ``urdf_text`` with plant step ``dt`` [s] and wheel friction ``mu``."""
    urdf = yourdfpy.URDF.load(io.BytesIO(urdf_text.encode()), build_scene_graph=False, load_meshes=False)
    children: dict[str, list] = {}
    for joint in urdf.robot.joints:
        if joint.origin is not None and np.abs(joint.origin[:3, :3] - np.eye(3)).max() > 1e-12:
            raise ValueError(f"joint {joint.name!r} is rotated; the generator handles translations only")
        children.setdefault(joint.parent, []).append(joint)
    links = {link.name: link for link in urdf.robot.links}

    def body(name: str) -> str:
        link, parts = links[name], []
        inertial = link.inertial
        if inertial is not None and inertial.mass > 0:
            J, pos = inertial.inertia, inertial.origin[:3, 3]
            full = [J[0, 0], J[1, 1], J[2, 2], J[0, 1], J[0, 2], J[1, 2]]
            parts.append(
                f'<inertial pos="{_numbers(pos)}" mass="{inertial.mass:.12g}" fullinertia="{_numbers(full)}"/>'
            )
        if name.startswith("caster"):
            parts.append(
                '<geom type="sphere" size="0.04" condim="1" priority="1" friction="0 0 0" contype="1" conaffinity="1"/>'
            )
        elif name.startswith("wheel"):
            parts.append(
                f'<geom type="sphere" size="0.11" condim="3" friction="{mu} 0 0" contype="1" conaffinity="1"/>'
            )
        for joint in children.get(name, []):
            pos = _numbers(joint.origin[:3, 3])
            hinge = (
                ""
                if joint.type == "fixed"
                else f'<joint name="{joint.name}" type="hinge" axis="{_numbers(joint.axis)}"/>'
            )
            parts.append(f'<body name="{joint.child}" pos="{pos}">{hinge}{body(joint.child)}</body>')
        return "".join(parts)

    return f"""<mujoco model="mm_pin">
  <option timestep="{dt}" cone="elliptic" impratio="100" integrator="implicitfast"/>
  <default><geom contype="0" conaffinity="0" solref="{tc * dt} 1" solimp="0.99 0.999 0.0001"/></default>
  <worldbody>
    <geom name="ground" type="plane" size="50 50 0.1" friction="{mu} 0 0" condim="3" contype="1" conaffinity="1"/>
    <body name="base_link" pos="0 0 0.11"><freejoint name="root"/>{body("base_link")}</body>
  </worldbody>
</mujoco>"""
