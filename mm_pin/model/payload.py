"""A payload at the tip: a change of the plant, made by editing the URDF with yourdfpy.

Unlike the torque disturbances, a payload changes the robot's inertia. The controllers
keep their nominal model (or fixed IN), so the payload is a model mismatch. The plant is
rebuilt from the edited URDF text in memory; no file is written.
"""

from __future__ import annotations

import io

import numpy as np

from mm_pin.errors import URDFError
from mm_pin.model.robot import MobileManipulator
from mm_pin.validation import as_positive


def with_payload(robot: MobileManipulator, mass: float, radius: float = 0.03) -> MobileManipulator:
    """The robot with a point-like payload of ``mass`` kg added to its tip link.

    The payload is a solid sphere of ``radius`` [m] centred at the tip E; the tip link's
    mass and inertia (about its own centre of mass) are combined with it.

    Parameters
    ----------
    robot : MobileManipulator
        The nominal robot.
    mass : float
        Payload mass in [kg], >= 0.
    radius : float, optional
        Payload radius in [m] (its own rotational inertia, 2/5 m r^2).
    """
    import yourdfpy  # here, not at the top: importing it (and trimesh with it) takes most of a second

    mass = as_positive(mass, "payload mass", allow_zero=True)
    radius = as_positive(radius, "payload radius", allow_zero=True)
    urdf = yourdfpy.URDF.load(
        io.BytesIO(robot.urdf_xml.encode()),
        build_scene_graph=False,
        load_meshes=False,
        filename_handler=yourdfpy.filename_handler_null,
    )
    link = urdf.link_map.get(robot.end_effector)
    if link is None or link.inertial is None:
        raise URDFError(
            f"{robot.source}: the end effector's link {robot.end_effector!r} needs an <inertial> to add a payload"
        )
    inertial = link.inertial
    m0 = float(inertial.mass)
    c0 = np.asarray(inertial.origin)[:3, 3] if inertial.origin is not None else np.zeros(3)
    m = m0 + mass
    c = (m0 * c0) / m  # payload centred at the link origin (E)
    I_sphere = 0.4 * mass * radius**2 * np.eye(3)

    def shifted(inertia: np.ndarray, mi: float, p: np.ndarray) -> np.ndarray:
        return inertia + mi * (p @ p * np.eye(3) - np.outer(p, p))

    I0 = np.asarray(inertial.inertia)
    I_new = shifted(I0, m0, c0 - c) + shifted(I_sphere, mass, -c)
    origin = np.eye(4) if inertial.origin is None else np.array(inertial.origin)
    origin[:3, 3] = c
    link.inertial = yourdfpy.Inertial(mass=m, inertia=I_new, origin=origin)
    xml = urdf.write_xml_string()
    if isinstance(xml, bytes):
        xml = xml.decode("utf-8")
    return robot.variant(xml, source=f"{robot.source} + {mass:g} kg payload at the tip")


def with_inertia_scale(robot: MobileManipulator, scale: float) -> MobileManipulator:
    """The robot with every body's mass and inertia multiplied by ``scale`` (> 0), centres of mass kept.

    M_r is linear in the inertial parameters, so the plant's M_r is ``scale`` times the
    robot's: the model mismatch of an inertia error of ``scale - 1``.
    """
    import yourdfpy  # here, not at the top (as in with_payload)

    scale = as_positive(scale, "inertia scale")
    urdf = yourdfpy.URDF.load(
        io.BytesIO(robot.urdf_xml.encode()),
        build_scene_graph=False,
        load_meshes=False,
        filename_handler=yourdfpy.filename_handler_null,
    )
    for link in urdf.link_map.values():
        inertial = link.inertial
        if inertial is not None:
            link.inertial = yourdfpy.Inertial(
                mass=scale * float(inertial.mass), inertia=scale * np.asarray(inertial.inertia), origin=inertial.origin
            )
    xml = urdf.write_xml_string()
    if isinstance(xml, bytes):
        xml = xml.decode("utf-8")
    return robot.variant(xml, source=f"{robot.source} x {scale:g} inertia")
