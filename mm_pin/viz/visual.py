"""One robot's visual geometry in a meshcat viewer, through Pinocchio's MeshcatVisualizer.

:class:`RobotVisual` is built on Pinocchio's own
:class:`pinocchio.visualize.MeshcatVisualizer`, which turns the URDF's visual geometry into
meshcat objects and places them with :func:`pinocchio.updateGeometryPlacements`; nothing is
rendered here. It loads one robot's visual geometry under a meshcat path prefix, places it
at a configuration (now, or in one frame of a meshcat animation) and computes the world
transform of each geometry object.

The URDF's mesh visuals are resolved against the folder of the robot's URDF file, and
checked to exist, before Pinocchio reads them (see :class:`RobotVisual`); a mesh that
cannot be found or loaded is an :class:`~mm_pin.errors.URDFError` in one sentence.

Coordinates are Pinocchio's world frame: z up, the robot's base link at axle height, the
ground at ``z = -r`` (the wheel radius); lengths in [m].
"""

from __future__ import annotations

import os
import warnings
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from mm_pin.errors import InvalidInputError, URDFError, URDFWarning, one_line
from mm_pin.model.robot import MobileManipulator
from mm_pin.validation import FloatArray
from mm_pin.viz.viewer import check_viewer

with warnings.catch_warnings():
    # meshcat's visualizer module imports its server, which imports the deprecated
    # zmq.eventloop.ioloop: silence that one import-time warning.
    warnings.filterwarnings("ignore", message="zmq.eventloop.ioloop is deprecated", category=DeprecationWarning)
    import meshcat
    import meshcat.animation
    from pinocchio.visualize import MeshcatVisualizer
    from pinocchio.visualize.meshcat_visualizer import applyScalingOnHomegeneousTransform

__all__ = ["RobotVisual"]

#: Meshcat path (below the viewer's root ``/meshcat``) under which replays are drawn.
DEFAULT_ROOT = "mm_pin"


class RobotVisual:
    """One robot's visual geometry in a meshcat viewer, through Pinocchio's MeshcatVisualizer.

    The visual geometry is read from the robot's URDF text
    (``pin.buildGeomFromUrdfString(robot.model, urdf_xml, VISUAL)``, i.e. against the
    model built with the planar root joint) and loaded by
    :meth:`MeshcatVisualizer.loadViewerModel` under ``prefix``: geometry object ``name``
    is the meshcat node ``<prefix>/visuals/<name>``.

    Mesh visuals are resolved against the folder of the robot's URDF file
    (``Path(robot.source).parent``, for a robot made by
    :meth:`MobileManipulator.from_urdf`), and checked to exist, before Pinocchio reads
    them (see :func:`_resolve_mesh`):

    * a relative ``filename="meshes/arm.stl"`` (or ``file://meshes/arm.stl``) is
      ``<URDF folder>/meshes/arm.stl``; an absolute one is used as written;
    * ``package://NAME/REST`` is ``<URDF folder>/NAME/REST``, else ``<P>/NAME/REST`` for
      the nearest folder ``<P>/NAME`` holding the URDF (the ROS layout
      ``NAME/urdf/robot.urdf`` next to ``NAME/meshes/``), else ``<D>/NAME/REST`` for each
      folder D of ``package_path`` and then of ``ROS_PACKAGE_PATH`` (Pinocchio's own rule),
      else ``<P>/share/NAME/REST`` for each prefix P of ``AMENT_PREFIX_PATH`` (ROS 2).

    Parameters
    ----------
    robot : MobileManipulator
        The robot to draw.
    viewer : meshcat.Visualizer
        Where to draw it (see :func:`create_viewer`).
    prefix : str, optional
        Meshcat path of this robot below the viewer's root (``"mm_pin/robot"``).
    opacity : float, optional
        In (0, 1]; below 1 every geometry object is drawn semi-transparent (a "ghost").
    color : sequence of float, optional
        RGB (or RGBA) in [0, 1] replacing every URDF material colour.
    meshes : bool, optional
        Draw the visual meshes (False: each link's collision shape, on purpose).
    package_path : sequence of str or Path, optional
        Folders that hold ROS packages, searched for ``package://NAME/...`` before
        ``ROS_PACKAGE_PATH`` and ``AMENT_PREFIX_PATH`` (``mm-pin view --package-path``).

    Raises
    ------
    URDFError
        A visual mesh does not exist where it was looked for, is relative while the robot
        has no URDF file (built from text, e.g. replayed from a run file), or Pinocchio,
        coal or meshcat cannot load a visual; one sentence naming the link, the filename
        as written and the remedy.

    Attributes
    ----------
    visualizer : pinocchio.visualize.MeshcatVisualizer
        The Pinocchio visualizer (its ``model``, ``data``, ``visual_model``, ``visual_data``).
    geometry_names : tuple of str
        Names of the visual geometry objects (``"tip_0"`` is the tip's sphere).
    """

    def __init__(
        self,
        robot: MobileManipulator,
        viewer: meshcat.Visualizer,
        prefix: str = f"{DEFAULT_ROOT}/robot",
        *,
        opacity: float = 1.0,
        color: Sequence[float] | None = None,
        meshes: bool = True,
        package_path: Sequence[str | Path] = (),
    ) -> None:
        if not isinstance(robot, MobileManipulator):
            raise InvalidInputError(f"robot must be a MobileManipulator, got {type(robot).__name__}")
        self.robot = robot
        self.viewer = check_viewer(viewer)
        self.prefix = check_prefix(prefix)
        opacity = float(opacity)
        if not (0.0 < opacity <= 1.0):
            raise InvalidInputError(f"opacity = {opacity!r}, expected a number in (0, 1]")
        rgb = None
        if color is not None:
            rgb = np.asarray(color, dtype=float)
            if rgb.shape not in ((3,), (4,)) or not np.all((rgb >= 0) & (rgb <= 1)):
                raise InvalidInputError(f"color = {color!r}, expected 3 or 4 numbers in [0, 1]")
        urdf_xml, stand_ins = _visual_urdf(robot, meshes, package_path)  # mesh filenames resolved and checked
        if stand_ins and meshes:
            warnings.warn(
                f"{robot.source}: {len(stand_ins)} visual mesh(es) drawn as a primitive shape instead: "
                + "; ".join(stand_ins),
                URDFWarning,
                stacklevel=2,
            )
        #: The links drawn with a primitive in place of their mesh, each with the reason.
        self.stand_ins: tuple[str, ...] = tuple(stand_ins)
        try:
            visual_model = pin.buildGeomFromUrdfString(robot.model, urdf_xml, pin.GeometryType.VISUAL)
        except (ValueError, RuntimeError) as exc:  # Pinocchio's and coal's (hpp-fcl's) errors
            reason = one_line(exc).split(" message: ", 1)[-1]  # coal's: "From file: ... message: <reason>"
            raise URDFError(f"{robot.source}: Pinocchio cannot load the visual geometry: {reason}") from exc
        for obj in visual_model.geometryObjects:
            rgba = np.array(obj.meshColor, dtype=float)
            if rgb is not None:
                rgba[: rgb.size] = rgb
            rgba[3] *= opacity
            obj.meshColor = rgba
        self.visual_model = visual_model
        self.visualizer = MeshcatVisualizer(robot.model, None, visual_model)
        self.visualizer.initViewer(viewer=self.viewer, open=False, loadModel=False)
        _load_viewer_model(self.visualizer, self.prefix, robot.source)
        self.geometry_names: tuple[str, ...] = tuple(o.name for o in visual_model.geometryObjects)
        self._fid_F, self._fid_E = robot.task_frames

    def node_path(self, geometry_name: str) -> str:
        """Meshcat path (below the viewer's root) of a visual geometry object."""
        if geometry_name not in self.geometry_names:
            raise InvalidInputError(
                f"no visual geometry named {geometry_name!r}; names are {list(self.geometry_names)}"
            )
        return f"{self.prefix}/visuals/{geometry_name}"

    def _kinematics(self, q: ArrayLike) -> None:
        viz = self.visualizer
        pin.forwardKinematics(viz.model, viz.data, self.robot.q_to_pinocchio(q))
        pin.updateGeometryPlacements(viz.model, viz.data, viz.visual_model, viz.visual_data)

    def placements(self, q: ArrayLike) -> dict[str, FloatArray]:
        """World transforms of the visual geometry objects at configuration ``q``.

        Parameters
        ----------
        q : array_like, shape (nq,)
            Physical configuration (x, y, phi, theta_L, theta_R, the arm's coordinates) in [m]
            and [rad].

        Returns
        -------
        dict of str to ndarray, shape (4, 4)
            Geometry name to the homogeneous transform MeshcatVisualizer sets on its node
            (``oMg`` from ``pin.updateGeometryPlacements`` times the mesh scale), in [m].
        """
        self._kinematics(q)
        gmodel, gdata = self.visualizer.visual_model, self.visualizer.visual_data
        return {
            obj.name: applyScalingOnHomegeneousTransform(gdata.oMg[i].homogeneous, obj.meshScale)
            for i, obj in enumerate(gmodel.geometryObjects)
        }

    def display(self, q: ArrayLike) -> None:
        """Place the robot at configuration ``q`` (nq,) now (``MeshcatVisualizer.display``)."""
        self.visualizer.display(self.robot.q_to_pinocchio(q))

    def write_frame(self, frame: meshcat.animation.AnimationFrameVisualizer, q: ArrayLike) -> None:
        """Record the pose at configuration ``q`` (nq,) into one frame of a meshcat Animation.

        ``frame`` is ``animation.at_frame(viewer, k)``; each geometry node gets the same
        transform :meth:`MeshcatVisualizer.display` would set.
        """
        for name, T in self.placements(q).items():
            node = frame[self.node_path(name)]
            scale = np.linalg.norm(T[:3, :3], axis=0)
            if np.allclose(scale, 1.0):
                node.set_transform(T)
            else:  # a scaled mesh: a rigid transform plus a scale track
                R = T.copy()
                R[:3, :3] /= scale
                node.set_transform(R)
                node.set_property("scale", "vector3", scale.tolist())

    def frame_heights(self) -> tuple[float, float]:
        """Heights z in [m] of F and of the tip E above base_link's origin (constant: planar base)."""
        viz = self.visualizer
        pin.forwardKinematics(viz.model, viz.data, pin.neutral(viz.model))
        zF = pin.updateFramePlacement(viz.model, viz.data, self._fid_F).translation[2]
        zE = pin.updateFramePlacement(viz.model, viz.data, self._fid_E).translation[2]
        return float(zF), float(zE)

    def set_visible(self, visible: bool) -> None:
        """Show or hide this robot."""
        self.visualizer.displayVisuals(bool(visible))


#: What to do when a relative mesh has no URDF folder to be resolved against.
_NO_FOLDER_REMEDY = "pass --urdf PATH of the URDF next to its meshes (MobileManipulator.from_urdf(path) in Python)"


def _urdf_folder(robot: MobileManipulator) -> Path | None:
    """The folder of the robot's URDF file, or None for a robot built from text."""
    source = Path(robot.source)
    return source.resolve().parent if source.is_file() else None


def _resolve_mesh(
    filename: str, folder: Path | None, search: Sequence[str | Path] = ()
) -> tuple[Path | None, list[Path]]:
    """Where a URDF mesh ``filename`` is: (the existing file or None, the places looked at).

    Relative names (and ``file://`` ones) are taken in ``folder``; ``package://NAME/REST``
    in ``folder``, then in the parent of the nearest folder named NAME holding ``folder``,
    then in each folder of ``search`` (``<D>/NAME/REST``), of ``ROS_PACKAGE_PATH`` (the
    same) and of ``AMENT_PREFIX_PATH`` (``<P>/share/NAME/REST``, ROS 2's install prefixes;
    see :class:`RobotVisual`).

    Raises
    ------
    URDFError
        ``filename`` has a scheme other than ``package://``, ``model://`` or ``file://``.
    """
    scheme, sep, rest = filename.partition("://")
    candidates: list[Path] = []
    if not sep:
        rest = filename
    elif scheme == "file":
        pass
    elif scheme in ("package", "model"):
        package = rest.split("/", 1)[0]
        if folder is not None:
            candidates.append(folder / rest)
            candidates += [p.parent / rest for p in (folder, *folder.parents) if p.name == package]
        candidates += [Path(d) / rest for d in search]
        ros_paths = os.environ.get("ROS_PACKAGE_PATH", "")
        candidates += [Path(d) / rest for d in ros_paths.split(os.pathsep) if d]
        prefixes = os.environ.get("AMENT_PREFIX_PATH", "")
        candidates += [Path(d) / "share" / rest for d in prefixes.split(os.pathsep) if d]
        rest = ""
    else:
        raise URDFError(
            f"mesh filename {filename!r} has the scheme {scheme!r}, expected a path, package://, model:// or file://"
        )
    if rest:
        path = Path(rest)
        if path.is_absolute():
            candidates.append(path)
        elif folder is not None:
            candidates.append(folder / path)
    looked = list(dict.fromkeys(c.resolve() for c in candidates))
    return next((c for c in looked if c.is_file()), None), looked


def _visual_urdf(
    robot: MobileManipulator, meshes: bool = True, package_path: Sequence[str | Path] = ()
) -> tuple[str, list[str]]:
    """The robot's URDF text with every visual mesh filename replaced by its absolute path, and the stand-ins.

    Pinocchio is given absolute paths only, so that what it loads is the file checked
    here. A mesh that is not found, or that is not read (a robot built from URDF text, or
    ``meshes = False``), is replaced by the link's collision shape when that is a box,
    cylinder or sphere, else by a sphere of :data:`STAND_IN_RADIUS`; the second value
    lists each such link with the reason (empty when every mesh was found).

    Raises
    ------
    URDFError
        A visual mesh has no filename, or a scheme the package does not resolve.
    """
    source = robot.source
    try:
        root = ET.fromstring(robot.urdf_xml)
    except ET.ParseError as exc:
        raise URDFError(f"{source}: the URDF text does not parse as XML ({exc})") from exc
    folder = _urdf_folder(robot)
    changed = False
    stand_ins: list[str] = []
    for link in root.iter("link"):
        name = link.get("name", "?")
        for visual in link.findall("visual"):
            mesh = visual.find("geometry/mesh")
            if mesh is None:
                continue
            written = mesh.get("filename", "")
            if not written.strip():
                raise URDFError(
                    f"{source}: link {name!r} has a visual <mesh> without a filename; give the mesh file's path"
                )
            if not meshes:
                reason = "meshes off"
            elif folder is None:
                # Text with no file behind it (a replayed run's stored robot, a string): it names no file
                # to read, or a crafted result file could have the viewer read any local path into its page.
                reason = (
                    f"visual mesh {written!r} is not read for a robot built from URDF text, which has no file "
                    f"folder (a run's stored robot may come from anyone); {_NO_FOLDER_REMEDY}"
                )
            else:
                try:
                    found, looked = _resolve_mesh(written, folder, package_path)
                except URDFError as exc:
                    raise URDFError(f"{source}: link {name!r}: {exc}") from exc
                if found is not None:
                    mesh.set("filename", str(found))
                    changed = changed or str(found) != written
                    continue
                where = f"looked for {', '.join(map(str, looked))}" if looked else "nowhere to look for it"
                reason = (
                    f"visual mesh {written!r} not found ({where}); put the mesh file there or correct its filename "
                    "in the URDF"
                )
            shape = _stand_in(link, visual, mesh)
            stand_ins.append(f"link {name!r} as its {shape} ({reason})")
            changed = True
    return (ET.tostring(root, encoding="unicode") if changed else robot.urdf_xml), stand_ins


#: Radius in [m] of the sphere drawn for a link whose mesh is not drawn and whose collision shape is no primitive.
STAND_IN_RADIUS = 0.02
_PRIMITIVES = ("box", "cylinder", "sphere")


def _stand_in(link: ET.Element, visual: ET.Element, mesh: ET.Element) -> str:
    """Replace the visual's mesh by the link's collision primitive (with its origin), or a small sphere."""
    geometry = visual.find("geometry")
    assert geometry is not None  # the mesh was found below it
    geometry.remove(mesh)
    for collision in link.findall("collision"):
        shape = next((s for s in collision.findall("geometry/*") if s.tag in _PRIMITIVES), None)
        if shape is not None:
            geometry.append(ET.fromstring(ET.tostring(shape)))
            origin = visual.find("origin")
            if origin is not None:
                visual.remove(origin)
            placed = collision.find("origin")
            if placed is not None:
                visual.insert(0, ET.fromstring(ET.tostring(placed)))
            return f"collision {shape.tag}"
    ET.SubElement(geometry, "sphere", radius=repr(STAND_IN_RADIUS))
    return f"{STAND_IN_RADIUS:g} m sphere"


def _load_viewer_model(visualizer: MeshcatVisualizer, prefix: str, source: str) -> None:
    """``visualizer.loadViewerModel(rootNodeName=prefix)``, its load failures raised as URDFError.

    Pinocchio's MeshcatVisualizer reports a geometry object it fails to load (an
    unreadable mesh file) as a UserWarning and draws nothing for it; that warning is
    turned into an error here, every other warning is passed on.

    Raises
    ------
    URDFError
        A visual geometry object could not be loaded into the viewer.
    """
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            visualizer.loadViewerModel(rootNodeName=prefix)
        except (ValueError, RuntimeError, OSError) as exc:
            raise URDFError(f"{source}: the visual geometry cannot be loaded into meshcat: {one_line(exc)}") from exc
    for warning in caught:
        message = str(warning.message)
        if message.startswith("Error while loading geometry object"):
            raise URDFError(f"{source}: the visual geometry cannot be loaded into meshcat: {' '.join(message.split())}")
    for warning in caught:
        warnings.warn_explicit(warning.message, warning.category, warning.filename, warning.lineno)


def check_prefix(prefix: Any) -> str:
    """``prefix`` without its outer slashes, refused in a sentence unless a non-empty meshcat path."""
    if not isinstance(prefix, str) or not prefix.strip("/"):
        raise InvalidInputError(f"prefix must be a non-empty meshcat path such as 'mm_pin/robot', got {prefix!r}")
    return prefix.strip("/")
