"""URDF mesh visuals in the meshcat viewer (mm_pin.viz.visual.RobotVisual).

Each test writes a variant of the packaged URDF whose link ``arm_link_1`` is drawn with
a mesh (a binary STL tetrahedron written here) and loads it into an offline viewer, with
the working folder elsewhere (``monkeypatch.chdir``), so that a mesh found proves it was
resolved against the URDF's folder, not the working one.

Layouts used for ``package://pkg/meshes/box.stl``:

* ``flat``: the package folder sits next to the URDF, ``<dir>/robot.urdf`` and
  ``<dir>/pkg/meshes/box.stl``;
* ``ros``: the URDF is inside the package, ``<dir>/pkg/urdf/robot.urdf`` and
  ``<dir>/pkg/meshes/box.stl``.
"""

from __future__ import annotations

import os
import struct
import warnings
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from mm_pin import viz as vz
from mm_pin.errors import InvalidInputError, URDFError, URDFWarning
from mm_pin.model.robot import MobileManipulator, packaged_urdf_path
from mm_pin.viz.viewer import meshcat

MESH_LINK = "arm_link_1"
MESH_NODE = f"/meshcat/mm_pin/robot/visuals/{MESH_LINK}_0"  # Pinocchio names it <link>_<index>


def write_stl(path: Path, size: float = 0.05) -> bytes:
    """A binary STL tetrahedron with edges ``size`` in [m]; returns the bytes written."""
    corners = [(0.0, 0.0, 0.0), (size, 0.0, 0.0), (0.0, size, 0.0), (0.0, 0.0, size)]
    faces = [(0, 2, 1), (0, 1, 3), (0, 3, 2), (1, 2, 3)]
    data = bytearray(b"mm_pin test tetrahedron".ljust(80, b" "))
    data += struct.pack("<I", len(faces))
    for face in faces:
        data += struct.pack("<3f", 0.0, 0.0, 0.0)  # normal: recomputed by readers
        for index in face:
            data += struct.pack("<3f", *corners[index])
        data += struct.pack("<H", 0)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(bytes(data))
    return bytes(data)


def mesh_urdf(filename: str) -> str:
    """The packaged URDF with ``arm_link_1``'s visual geometry replaced by ``<mesh filename=...>``."""
    root = ET.fromstring(packaged_urdf_path().read_text(encoding="utf-8"))
    link = root.find(f"link[@name='{MESH_LINK}']")
    assert link is not None
    geometry = link.find("visual/geometry")
    assert geometry is not None
    for child in list(geometry):
        geometry.remove(child)
    ET.SubElement(geometry, "mesh", filename=filename)
    return ET.tostring(root, encoding="unicode")


def write_urdf(path: Path, filename: str) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(mesh_urdf(filename), encoding="utf-8")
    return path


@pytest.fixture
def elsewhere(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """An empty working folder, away from every URDF of the test."""
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    monkeypatch.chdir(cwd)
    return cwd


def drawn_type(viewer: meshcat.Visualizer) -> str:
    """The meshcat geometry type drawn for arm_link_1's visual (``_meshfile`` for a mesh)."""
    (geometry,) = viewer.window.scene()[MESH_NODE]["object"]["object"]["geometries"]
    return str(geometry["type"])


def drawn_mesh(viewer: meshcat.Visualizer) -> tuple[str, bytes]:
    """(format, file bytes) of the mesh meshcat holds for arm_link_1's visual."""
    command = viewer.window.scene()[MESH_NODE]["object"]
    (geometry,) = command["object"]["geometries"]
    assert geometry["type"] == "_meshfile"
    return geometry["format"], bytes(geometry["data"].data)


def test_relative_mesh_is_resolved_against_the_urdf_folder(tmp_path: Path, elsewhere: Path) -> None:
    stl = write_stl(tmp_path / "robot" / "meshes" / "box.stl")
    urdf = write_urdf(tmp_path / "robot" / "robot.urdf", "meshes/box.stl")
    robot = MobileManipulator.from_urdf(urdf)
    viewer = vz.create_viewer(offline=True)
    visual = vz.RobotVisual(robot, viewer)
    # Pinocchio loaded the file of the URDF's folder, and meshcat holds exactly its bytes.
    (mesh,) = [o for o in visual.visual_model.geometryObjects if o.name == f"{MESH_LINK}_0"]
    assert Path(mesh.meshPath) == (tmp_path / "robot" / "meshes" / "box.stl").resolve()
    assert drawn_mesh(viewer) == ("stl", stl)
    assert 'filename="meshes/box.stl"' in robot.urdf_xml  # the robot's own text is untouched


@pytest.mark.parametrize("urdf_at", ["robot.urdf", "pkg/urdf/robot.urdf"], ids=["flat", "ros"])
def test_package_uri_is_resolved_against_the_urdf_folder(
    tmp_path: Path, elsewhere: Path, monkeypatch: pytest.MonkeyPatch, urdf_at: str
) -> None:
    monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)
    stl = write_stl(tmp_path / "pkg" / "meshes" / "box.stl")
    urdf = write_urdf(tmp_path / urdf_at, "package://pkg/meshes/box.stl")
    viewer = vz.create_viewer(offline=True)
    vz.RobotVisual(MobileManipulator.from_urdf(urdf), viewer)
    assert drawn_mesh(viewer) == ("stl", stl)


def test_missing_mesh_is_drawn_as_the_collision_shape_naming_link_file_and_place(
    tmp_path: Path, elsewhere: Path
) -> None:
    write_stl(elsewhere / "meshes" / "box.stl")  # a decoy in the working folder: must not be used
    urdf = write_urdf(tmp_path / "robot" / "robot.urdf", "meshes/box.stl")
    robot = MobileManipulator.from_urdf(urdf)
    expected = str((tmp_path / "robot" / "meshes" / "box.stl").resolve())
    viewer = vz.create_viewer(offline=True)
    with pytest.warns(
        URDFWarning, match=r"link 'arm_link_1' as its collision \w+ \(visual mesh 'meshes/box.stl' not f"
    ) as info:
        visual = vz.RobotVisual(robot, viewer)
    assert drawn_type(viewer) != "_meshfile" and len(visual.stand_ins) == 1
    message = str(info[0].message)
    assert f"looked for {expected}" in message
    assert "correct its filename in the URDF" in message
    assert "\n" not in message


def test_missing_package_mesh_lists_every_place(
    tmp_path: Path, elsewhere: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(tmp_path / "ros"))
    urdf = write_urdf(tmp_path / "robot.urdf", "package://pkg/meshes/box.stl")
    with pytest.warns(URDFWarning, match=r"'package://pkg/meshes/box.stl' not found") as info:
        vz.RobotVisual(MobileManipulator.from_urdf(urdf), vz.create_viewer(offline=True))
    message = str(info[0].message)
    assert str(tmp_path.resolve() / "pkg" / "meshes" / "box.stl") in message
    assert str(tmp_path.resolve() / "ros" / "pkg" / "meshes" / "box.stl") in message


def test_relative_mesh_without_urdf_folder_gives_the_remedy(tmp_path: Path, elsewhere: Path) -> None:
    write_stl(elsewhere / "meshes" / "box.stl")  # even where the working folder has it
    robot = MobileManipulator.from_urdf_string(mesh_urdf("meshes/box.stl"))
    assert robot.source == "<string>"
    viewer = vz.create_viewer(offline=True)
    with pytest.warns(
        URDFWarning,
        match=r"^<string>: 1 visual mesh\(es\) drawn as a primitive .*link 'arm_link_1' .*visual mesh 'meshes/box.stl' "
        r"is not read .*pass --urdf PATH of the URDF next to its meshes",
    ):
        vz.RobotVisual(robot, viewer)
    assert drawn_type(viewer) != "_meshfile"


def test_a_robot_from_text_reads_no_mesh_file_even_absolute(tmp_path: Path, elsewhere: Path) -> None:
    """A stored robot may be crafted: from text, no mesh path at all is read (not even an absolute one)."""
    write_stl(tmp_path / "box.stl")
    robot = MobileManipulator.from_urdf_string(mesh_urdf(str(tmp_path / "box.stl")))
    viewer = vz.create_viewer(offline=True)
    with pytest.warns(URDFWarning, match=r"is not read for a robot built from URDF text.*--urdf PATH"):
        vz.RobotVisual(robot, viewer)
    assert drawn_type(viewer) != "_meshfile"  # the file was not read


def test_meshes_off_draws_the_shapes_on_purpose_without_a_warning(tmp_path: Path, elsewhere: Path) -> None:
    write_stl(tmp_path / "robot" / "meshes" / "box.stl")
    robot = MobileManipulator.from_urdf(write_urdf(tmp_path / "robot" / "robot.urdf", "meshes/box.stl"))
    viewer = vz.create_viewer(offline=True)
    with warnings.catch_warnings():
        warnings.simplefilter("error", URDFWarning)
        visual = vz.RobotVisual(robot, viewer, meshes=False)
    assert drawn_type(viewer) == "BoxGeometry"  # arm_link_1's collision shape in the packaged URDF is a box
    assert visual.stand_ins == ("link 'arm_link_1' as its collision box (meshes off)",)


def test_absolute_mesh_of_a_urdf_file_is_read(tmp_path: Path, elsewhere: Path) -> None:
    stl = write_stl(tmp_path / "box.stl")
    robot = MobileManipulator.from_urdf(write_urdf(tmp_path / "robot.urdf", str(tmp_path / "box.stl")))
    viewer = vz.create_viewer(offline=True)
    vz.RobotVisual(robot, viewer)
    assert drawn_mesh(viewer) == ("stl", stl)


@pytest.mark.parametrize(
    ("filename", "content", "message"),
    [
        ("meshes/box.stl", b"not an STL file", r"Pinocchio cannot load the visual geometry: .*box\.stl"),
        ("http://example.org/box.stl", None, r"mesh filename 'http://example\.org/box\.stl' has the scheme 'http'"),
    ],
    ids=["corrupt-stl", "unknown-scheme"],
)
def test_unloadable_mesh_is_a_urdf_error(
    tmp_path: Path, elsewhere: Path, filename: str, content: bytes | None, message: str
) -> None:
    if content is not None:
        (tmp_path / "meshes").mkdir()
        (tmp_path / "meshes" / "box.stl").write_bytes(content)
    robot = MobileManipulator.from_urdf(write_urdf(tmp_path / "robot.urdf", filename))
    with pytest.raises(URDFError, match=message) as info:
        vz.RobotVisual(robot, vz.create_viewer(offline=True))
    assert "\n" not in str(info.value)


@pytest.mark.parametrize("where", ["argument", "ament"])
def test_package_meshes_are_found_on_the_package_path_and_under_ament_prefixes(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, where: str
) -> None:
    """package://NAME/REST: in a --package-path folder (<D>/NAME/REST) or an AMENT prefix (<P>/share/NAME/REST)."""
    from mm_pin.viz.visual import _resolve_mesh

    monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)
    monkeypatch.delenv("AMENT_PREFIX_PATH", raising=False)
    root = tmp_path / ("packages" if where == "argument" else "install/share")
    mesh = root / "my_robot_description" / "meshes" / "arm.stl"
    mesh.parent.mkdir(parents=True)
    mesh.write_bytes(b"solid arm\nendsolid arm\n")
    folder = tmp_path / "elsewhere"
    folder.mkdir()
    name = "package://my_robot_description/meshes/arm.stl"
    found, looked = _resolve_mesh(name, folder)
    assert found is None and mesh.resolve() not in looked
    if where == "argument":
        found, _ = _resolve_mesh(name, folder, [tmp_path / "packages"])
    else:
        monkeypatch.setenv("AMENT_PREFIX_PATH", f"{tmp_path / 'nothing'}{os.pathsep}{tmp_path / 'install'}")
        found, _ = _resolve_mesh(name, folder)
    assert found == mesh.resolve()


def test_replay_options_take_package_folders_as_paths_or_names(tmp_path: Path) -> None:
    assert vz.ReplayOptions(package_path=[tmp_path, "x"]).package_path == (str(tmp_path), "x")
    assert vz.ReplayOptions(package_path=None).package_path == ()  # type: ignore[arg-type]
    with pytest.raises(InvalidInputError, match="expected a sequence of folders"):
        vz.ReplayOptions(package_path="one/folder")  # type: ignore[arg-type]
