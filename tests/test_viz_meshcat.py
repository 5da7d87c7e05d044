"""Meshcat replays, HTML export and live view (mm_pin.viz), without a browser.

Everything runs on offline viewers (no server, no socket) except one test that checks,
on meshcat's real server started on 127.0.0.1, that the offline viewer records the same
scene and writes the same HTML.
"""

from __future__ import annotations

import base64
import re
import webbrowser
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
import pytest
import umsgpack

from mm_pin import viz as vz
from mm_pin.errors import InvalidInputError, MMPinError, ResultExistsError
from mm_pin.laws.controller import FunctionController, ZeroTorque
from mm_pin.model.robot import MobileManipulator
from mm_pin.sim.simulator import SimResult, Simulator
from mm_pin.viz.viewer import meshcat  # the meshcat package, imported there without its import-time warning

Q0 = np.array([0.0, 0.0, 0.0, 0.0, 0.0, -1.0, 1.2])
NU0 = np.array([2.0, 1.5, 0.2, -0.2])
DURATION = 1.5
ROOT = "/meshcat/mm_pin"


@pytest.fixture(scope="module")
def run(robot: MobileManipulator) -> SimResult:
    """1.5 s of the open-loop robot (ZeroTorque), sampled every 1 ms."""
    return Simulator(robot, dt=1e-3).run(ZeroTorque(), Q0, NU0, DURATION)


@pytest.fixture(scope="module")
def damped(robot: MobileManipulator) -> SimResult:
    """A second, shorter run (1.0 s) with viscous damping on every actuator."""
    controller = FunctionController(lambda t, y: -0.5 * y.nu, name="damped")
    return Simulator(robot, dt=1e-3).run(controller, Q0, NU0, 1.0)


@pytest.fixture(autouse=True)
def no_browser(monkeypatch: pytest.MonkeyPatch) -> None:
    """Headless guarantee: any attempt to open a browser fails the test."""

    def refuse(*args: Any, **kwargs: Any) -> bool:
        raise AssertionError(f"a browser was opened: {args}")

    for name in ("open", "open_new", "open_new_tab"):
        monkeypatch.setattr(webbrowser, name, refuse)


def offline() -> meshcat.Visualizer:
    return vz.create_viewer(offline=True)


def lowered_clips(viewer: meshcat.Visualizer) -> dict[str, dict[str, Any]]:
    """The animation as recorded by the viewer: node path to {track name: keys}."""
    animation = viewer.window.scene()[""]["animation"]
    assert animation is not None, "no set_animation was sent"
    return {
        entry["path"]: {track["name"]: track["keys"] for track in entry["clip"]["tracks"]}
        for entry in animation["animations"]
    }


def html_commands(html: str) -> list[dict[str, Any]]:
    """Decode the meshcat commands embedded in a static HTML page."""
    blobs = re.findall(r'fetch\("data:application/octet-binary;base64,([A-Za-z0-9+/=]+)"\)', html)
    return [umsgpack.unpackb(base64.b64decode(blob)) for blob in blobs]


# ---------------------------------------------------------------------------- replay
@pytest.mark.parametrize(("speed", "fps", "n_frames"), [(1.0, 30.0, 46), (2.0, 30.0, 23), (0.5, 10.0, 31)])
def test_replay_has_one_keyframe_per_playback_frame(
    robot: MobileManipulator, run: SimResult, speed: float, fps: float, n_frames: int
) -> None:
    vis = offline()
    rep = vz.replay(run, robot, viewer=vis, speed=speed, fps=fps)
    # 1.5 s simulated, played at `speed`, sampled at `fps`, both ends included.
    assert n_frames == int(np.floor(DURATION / speed * fps)) + 1
    assert rep.n_frames == n_frames
    np.testing.assert_allclose(rep.frame_times, np.arange(n_frames) / fps)
    np.testing.assert_allclose(rep.sim_times, np.arange(n_frames) * speed / fps)
    clips = lowered_clips(vis)
    geometry = rep.scenes[0].geometry_names
    assert set(clips) == {f"{ROOT}/0_zero/visuals/{name}" for name in geometry}
    for tracks in clips.values():
        assert set(tracks) == {".position", ".quaternion"}
        for keys in tracks.values():
            assert [key["time"] for key in keys] == list(range(n_frames))
    entry = vis.window.scene()[""]["animation"]["animations"][0]
    assert entry["clip"]["fps"] == fps
    assert vis.window.command_counts["set_animation"] == 1


def test_tip_keyframes_are_the_tip_of_the_sampled_configuration(robot: MobileManipulator, run: SimResult) -> None:
    vis = offline()
    speed, fps = 1.0, 30.0
    rep = vz.replay(run, robot, viewer=vis, speed=speed, fps=fps)
    tip = lowered_clips(vis)[f"{ROOT}/0_zero/visuals/tip_0"]
    model, data = robot.model, robot.model.createData()
    fid_tip = model.getFrameId("tip")
    for k in (0, 7, 23, rep.n_frames - 1):
        # The sample shown at frame k, found independently: time k speed / fps, dt = 1 ms.
        i = round(k * speed / fps / 1e-3)
        assert rep.sample_indices[0][k] == i
        q = run.q[i]
        position = np.array(tip[".position"][k]["value"])
        np.testing.assert_allclose(position[:2], robot.tip(q), atol=1e-12)
        # and Pinocchio's tip frame, computed here from the model, in 3-D
        pin.forwardKinematics(model, data, robot.q_to_pinocchio(q))
        oMtip = pin.updateFramePlacement(model, data, fid_tip)
        np.testing.assert_allclose(position, oMtip.translation, atol=1e-12)
        # The tip's orientation: a yaw of phi + theta_1 + theta_2 (meshcat quaternion x, y, z, w).
        x, y, z, w = tip[".quaternion"][k]["value"]
        yaw = q[2] + q[5] + q[6]
        np.testing.assert_allclose(abs(np.dot([x, y, z, w], [0, 0, np.sin(yaw / 2), np.cos(yaw / 2)])), 1.0, atol=1e-9)
        np.testing.assert_allclose(rep.frame_transform(0, "tip_0", k)[:3, :3], oMtip.rotation, atol=1e-9)


def test_every_keyframe_is_pinocchios_geometry_placement(robot: MobileManipulator, run: SimResult) -> None:
    vis = offline()
    rep = vz.replay(run, robot, viewer=vis, fps=10.0)
    visual = pin.buildGeomFromUrdfString(robot.model, robot.urdf_xml, pin.GeometryType.VISUAL)
    data, gdata = robot.model.createData(), visual.createData()
    k = rep.n_frames // 2
    q = run.q[rep.sample_indices[0][k]]
    pin.forwardKinematics(robot.model, data, robot.q_to_pinocchio(q))
    pin.updateGeometryPlacements(robot.model, data, visual, gdata)
    for i, obj in enumerate(visual.geometryObjects):
        np.testing.assert_allclose(rep.frame_transform(0, obj.name, k), gdata.oMg[i].homogeneous, atol=1e-9)
    # The static pose (before playing) is the first sample's, as MeshcatVisualizer.display sets it.
    scene = vis.window.scene()
    first = rep.scenes[0].placements(run.q[0])
    for name, T in first.items():
        matrix = np.array(scene[f"{ROOT}/0_zero/visuals/{name}"]["transform"]["matrix"]).reshape(4, 4).T
        np.testing.assert_allclose(matrix, T, atol=1e-6)


def test_two_runs_side_by_side_second_is_a_ghost(robot: MobileManipulator, run: SimResult, damped: SimResult) -> None:
    vis = offline()
    rep = vz.replay([run, damped], robot, viewer=vis, ghost_opacity=0.3)
    assert rep.names == ("0_zero", "1_damped")
    scene = vis.window.scene()

    def materials(prefix: str) -> list[dict[str, Any]]:
        return [
            node["object"]["object"]["materials"][0]
            for path, node in scene.items()
            if path.startswith(f"{ROOT}/{prefix}/visuals/") and node["object"] is not None
        ]

    solid, ghost = materials("0_zero"), materials("1_damped")
    visuals = robot.urdf_xml.count("<visual>")  # 11: chassis, its badge, 2 x 2 wheel parts, 2 casters, 2 links, tip
    assert len(solid) == len(ghost) == visuals == 11
    assert all(m["opacity"] == 1.0 and not m["transparent"] for m in solid)
    assert all(m["opacity"] == pytest.approx(0.3) and m["transparent"] for m in ghost)
    # The URDF colours are kept: the tip sphere is red in both.
    assert {m["color"] for m in solid} == {m["color"] for m in ghost}
    # One timeline: the shorter run holds its last sample once it has ended.
    idx = rep.sample_indices[1]
    assert rep.n_frames == 46 and idx[-1] == len(damped) - 1
    assert np.all(idx[rep.sim_times >= damped.t[-1]] == len(damped) - 1)
    clips = lowered_clips(vis)
    last = np.array(clips[f"{ROOT}/1_damped/visuals/tip_0"][".position"][-1]["value"])
    np.testing.assert_allclose(last[:2], robot.tip(damped.q[-1]), atol=1e-12)


def test_traces_and_references_are_lines(robot: MobileManipulator, run: SimResult) -> None:
    vis = offline()
    ref_F = np.column_stack([np.linspace(0.3, 1.0, 50), np.zeros(50)])
    ref_E = np.column_stack([np.linspace(0.8, 1.5, 20), np.full(20, -0.3)])
    vz.replay(run, robot, viewer=vis, reference_F=ref_F, reference_tip=ref_E, max_trace_points=300)
    scene = vis.window.scene()

    def line(path: str) -> tuple[np.ndarray, int, str]:
        obj = scene[path]["object"]["object"]
        attribute = obj["geometries"][0]["data"]["attributes"]["position"]
        points = np.frombuffer(attribute["array"].data, dtype=np.float32).reshape(-1, 3)
        return points, obj["materials"][0]["color"], obj["object"]["type"]

    trace_F, color_F, kind = line(f"{ROOT}/0_zero/traces/F")
    assert kind == "Line" and len(trace_F) == 300
    np.testing.assert_allclose(trace_F[0, :2], robot.point_F(run.q[0]), atol=1e-6)
    np.testing.assert_allclose(trace_F[-1, :2], robot.point_F(run.q[-1]), atol=1e-6)
    np.testing.assert_allclose(trace_F[:, 2], 0.17, atol=1e-6)  # F's height above the axle
    trace_E, color_E, _ = line(f"{ROOT}/0_zero/traces/tip")
    np.testing.assert_allclose(trace_E[-1, :2], robot.tip(run.q[-1]), atol=1e-6)
    np.testing.assert_allclose(trace_E[:, 2], 0.205, atol=1e-6)
    got_ref_F, ref_color_F, _ = line(f"{ROOT}/reference/F")
    got_ref_E, ref_color_E, _ = line(f"{ROOT}/reference/tip")
    np.testing.assert_allclose(got_ref_F[:, :2], ref_F, atol=1e-6)
    np.testing.assert_allclose(got_ref_E[:, :2], ref_E, atol=1e-6)
    assert {ref_color_F, ref_color_E}.isdisjoint({color_F, color_E})
    # The ground grid lies on the ground plane z = -r.
    ground, _, kind = line(f"{ROOT}/ground")
    assert kind == "LineSegments"
    np.testing.assert_allclose(ground[:, 2], -robot.geometry.r, atol=1e-6)
    # meshcat's camera looks at the origin: the replay's root (and meshcat's axes) is
    # shifted by minus the centre of everything drawn.
    xy = np.vstack([trace_F[:, :2], trace_E[:, :2], ref_F, ref_E])
    centre = 0.5 * (xy.min(axis=0) + xy.max(axis=0))
    for path in (ROOT, "/Axes"):
        shift = np.array(scene[path]["transform"]["matrix"]).reshape(4, 4).T
        np.testing.assert_allclose(shift[:2, 3], -centre, atol=1e-6)
        np.testing.assert_allclose(shift[:3, :3], np.eye(3))


def test_without_traces_nothing_but_the_robot(robot: MobileManipulator, run: SimResult) -> None:
    vis = offline()
    vz.replay(run, robot, viewer=vis, draw_traces=False, ground=False)
    paths = [p for p, node in vis.window.scene().items() if node["object"] is not None]
    assert all(p.startswith(f"{ROOT}/0_zero/visuals/") for p in paths), paths


# ---------------------------------------------------------------------------- export
def test_export_html_writes_a_self_contained_page(robot: MobileManipulator, run: SimResult, tmp_path: Path) -> None:
    path = vz.export_html([run], tmp_path / "replay", robot, speed=2.0)
    assert path == tmp_path / "replay.html" and path.is_file()
    html = path.read_text(encoding="utf-8")
    assert "new MeshCat.Viewer(" in html
    assert "<script src=" not in html and "<link" not in html  # everything inline
    commands = html_commands(html)
    kinds = [c["type"] for c in commands]
    assert kinds.count("set_animation") == 1
    animation = next(c for c in commands if c["type"] == "set_animation")
    paths = {entry["path"] for entry in animation["animations"]}
    assert f"{ROOT}/0_zero/visuals/tip_0" in paths
    keys = animation["animations"][0]["clip"]["tracks"][0]["keys"]
    assert len(keys) == 23  # 1.5 s at speed 2, 30 fps
    assert animation["options"] == {"play": True, "repetitions": 1}
    assert kinds.count("set_object") >= 10 + 3  # robot, two traces, ground
    assert not list(tmp_path.glob("*.partial"))


def test_export_html_never_overwrites_silently(robot: MobileManipulator, run: SimResult, tmp_path: Path) -> None:
    target = tmp_path / "replay.html"
    target.write_text("keep me", encoding="utf-8")
    with pytest.raises(ResultExistsError, match=r"replay\.html' exists; pass overwrite=True") as info:
        vz.export_html(run, target, robot)
    assert isinstance(info.value, FileExistsError) and isinstance(info.value, MMPinError)
    assert target.read_text(encoding="utf-8") == "keep me"
    vz.export_html(run, target, robot, overwrite=True, fps=5.0)
    assert "MeshCat.Viewer" in target.read_text(encoding="utf-8")


def test_export_html_needs_an_existing_folder(robot: MobileManipulator, run: SimResult, tmp_path: Path) -> None:
    with pytest.raises(InvalidInputError, match="does not exist"):
        vz.export_html(run, tmp_path / "missing" / "replay.html", robot)


# ---------------------------------------------------------------------------- bad input
def test_empty_results_are_refused(robot: MobileManipulator, tmp_path: Path) -> None:
    for call in (
        lambda: vz.replay([], robot, viewer=offline()),
        lambda: vz.export_html([], tmp_path / "x.html", robot),
    ):
        with pytest.raises(InvalidInputError, match="results is empty; expected at least one SimResult") as info:
            call()
        assert isinstance(info.value, MMPinError) and isinstance(info.value, ValueError)
    assert not (tmp_path / "x.html").exists()


@pytest.mark.parametrize("speed", [0.0, -1.0, float("nan"), float("inf"), "fast"])
def test_bad_speed_is_refused(robot: MobileManipulator, run: SimResult, speed: Any) -> None:
    with pytest.raises(InvalidInputError, match=r"ReplayOptions\.speed = .*expected a (finite )?number > 0"):
        vz.replay(run, robot, viewer=offline(), speed=speed)
    with pytest.raises(InvalidInputError, match=r"ReplayOptions\.speed"):
        vz.ReplayOptions(speed=speed)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"fps": 0}, r"ReplayOptions\.fps = 0"),
        ({"ghost_opacity": 1.5}, r"ghost_opacity = 1\.5, expected a number in \(0, 1\]"),
        ({"max_trace_points": 1}, r"max_trace_points = 1, expected an integer >= 2"),
        ({"repetitions": 0}, r"repetitions = 0"),
        ({"background": "black"}, r"background = 'black'"),
        ({"sped": 2.0}, r"unknown replay option\(s\) \['sped'\]"),
        ({"reference_F": np.zeros((5, 3))}, r"reference_F has shape \(5, 3\), expected \(K, 2\)"),
        ({"reference_tip": [[0.0, np.nan], [1.0, 1.0]]}, r"reference_tip has non-finite entries"),
        ({"names": ["a", "b"]}, r"names must be a sequence of 1 strings"),
        ({"viewer": "http://127.0.0.1:7000"}, r"viewer must be a meshcat.Visualizer"),
    ],
)
def test_bad_replay_arguments_name_the_value(
    robot: MobileManipulator, run: SimResult, kwargs: dict[str, Any], message: str
) -> None:
    kwargs.setdefault("viewer", offline())
    with pytest.raises(InvalidInputError, match=message):
        vz.replay(run, robot, **kwargs)


def test_results_must_be_sim_results(robot: MobileManipulator, run: SimResult) -> None:
    with pytest.raises(InvalidInputError, match=r"results\[1\] is a ndarray, expected a SimResult"):
        vz.replay([run, run.q], robot, viewer=offline())
    with pytest.raises(InvalidInputError, match="robot must be a MobileManipulator or a sequence of 2"):
        vz.replay([run, run], [robot], viewer=offline())


def test_offline_viewer_cannot_be_opened() -> None:
    vis = offline()
    assert vz.is_offline(vis)
    with pytest.raises(MMPinError, match="no web page to open"):
        vis.open()
    with pytest.raises(InvalidInputError, match="offline=True"):
        vz.create_viewer("tcp://127.0.0.1:6000", offline=True)


# ---------------------------------------------------------------------------- live view
class FakeClock:
    def __init__(self) -> None:
        self.now = 0.0
        self.slept: list[float] = []

    def __call__(self) -> float:
        return self.now

    def sleep(self, seconds: float) -> None:
        self.slept.append(seconds)
        self.now += seconds


def test_live_viewer_is_throttled_and_never_sleeps_headless(robot: MobileManipulator, run: SimResult) -> None:
    clock = FakeClock()
    vis = offline()
    options = vz.LiveOptions(max_rate=16.0, realtime=True)
    live = vz.LiveViewer(robot, vis, options=options, clock=clock, sleep=clock.sleep)
    assert live.headless
    before = vis.window.command_counts.get("set_transform", 0)
    for k, (t, q) in enumerate(zip(run.t, run.q, strict=True)):  # the callback form
        clock.now = k / 1024  # 1/1024 s of wall time per step (exact in binary)
        live(t, q)
    # At most 16 poses per second: one every 64 steps, at k = 0, 64, ..., 1472.
    assert live.n_offered == len(run) == 1501 and live.n_sent == 1500 // 64 + 1 == 24
    assert clock.slept == []  # realtime is ignored by an offline viewer
    assert live.flush()  # the last pose, dropped by the rate limit, is sent now
    assert not live.flush()
    sent = vis.window.command_counts["set_transform"] - before
    assert sent == 25 * len(live.scene.geometry_names)
    # The tip's node is at the last configuration, and the traces follow the poses sent.
    scene = vis.window.scene()
    matrix = np.array(scene[f"{ROOT}/live/visuals/tip_0"]["transform"]["matrix"]).reshape(4, 4).T
    np.testing.assert_allclose(matrix[:2, 3], robot.tip(run.q[-1]), atol=1e-6)
    assert scene[f"{ROOT}/live/traces/tip"]["object"] is not None
    live.clear_trace()
    assert f"{ROOT}/live/traces/tip" not in vis.window.scene()


class RecordingWindow:
    """A meshcat window that is not offline (it stands for a live server)."""

    def __init__(self) -> None:
        self.sent: list[str] = []

    def send(self, command: Any) -> None:
        self.sent.append(command.lower()["type"])


def test_live_viewer_realtime_paces_to_simulated_time(robot: MobileManipulator) -> None:
    clock = FakeClock()
    vis = meshcat.Visualizer(window=RecordingWindow())
    live = vz.LiveViewer(robot, vis, options=vz.LiveOptions(realtime=True, trace=False), clock=clock, sleep=clock.sleep)
    assert not live.headless
    for k in range(11):  # simulated 0.1 s per call, computed instantly
        live.show(Q0, t=0.1 * k)
    np.testing.assert_allclose(clock.slept, [0.1] * 10)
    assert live.n_sent == 11  # 0.1 s apart: all under the 30 Hz limit


def test_live_options_are_checked() -> None:
    with pytest.raises(InvalidInputError, match=r"LiveOptions\.max_rate = 0"):
        vz.LiveOptions(max_rate=0)
    with pytest.raises(InvalidInputError, match=r"LiveOptions\.max_trace_points"):
        vz.LiveOptions(max_trace_points=1)


# ---------------------------------------------------------------------------- real server
class Tee:
    """Send every command to two windows."""

    def __init__(self, *windows: Any) -> None:
        self.windows = windows

    def send(self, command: Any) -> None:
        for window in self.windows:
            window.send(command)


def test_offline_viewer_matches_meshcats_server(robot: MobileManipulator, run: SimResult) -> None:
    """The same commands give the same static HTML offline and on meshcat's loopback server."""
    try:
        server = vz.create_viewer()  # meshcat-server subprocess on 127.0.0.1
    except Exception as exc:  # pragma: no cover - depends on the machine
        pytest.skip(f"meshcat's server cannot be started here: {exc}")
    try:
        assert server.window.zmq_url.startswith("tcp://127.0.0.1:")
        recorder = vz.OfflineWindow()
        both = meshcat.Visualizer(window=Tee(server.window, recorder))
        vz.replay(run, robot, viewer=both, fps=10.0, reference_tip=[[0.8, -0.3], [1.5, -0.3]])
        served = server.static_html()
        assert served == recorder.get_scene()
        assert sum(c["type"] == "set_animation" for c in html_commands(served)) == 1
        # The live view streams to the same server.
        live = vz.LiveViewer(robot, server, prefix="mm_pin/live")
        assert not live.headless and live.show(run.q[-1], force=True)
        paths = {c["path"] for c in html_commands(server.static_html()) if c["type"] == "set_transform"}
        assert f"{ROOT}/live/visuals/tip_0" in paths
    finally:
        vz.shutdown_viewer(server)
    assert server.window.server_proc.poll() is not None


def test_a_run_is_marked_from_its_first_unphysical_sample_and_a_physical_one_is_not(robot: MobileManipulator) -> None:
    """The paper's unlimited start is not physical from t = 0: a red ball rides over the robot, visible from the
    first frame; the ramped start is physical throughout: no ball. The marker follows the platform."""
    from mm_pin.experiments.compare import run_one
    from mm_pin.experiments.scenarios import Scenario

    paper = run_one(robot, "rac-afc", Scenario("none", duration=0.3, settle=0.1, limits=False)).result
    ramped = run_one(robot, "rac-afc", Scenario("none", duration=0.3, settle=0.1, start="ramped")).result
    from mm_pin.viz.replays import physical_until

    assert physical_until(paper, robot) == 0.0 and physical_until(ramped, robot) is None
    vis = offline()
    rep = vz.replay([paper, ramped], [robot, robot], viewer=vis, names=["paper", "ramped"])
    clips = lowered_clips(vis)
    mark = clips[f"{ROOT}/paper/not_physical"]
    assert [key["value"] for key in mark[".visible"]] == [True] * rep.n_frames
    xy = np.array([key["value"][:2] for key in mark[".position"]])
    np.testing.assert_allclose(xy, paper.q[rep.sample_indices[0], :2], atol=1e-12)
    assert not any(path.startswith(f"{ROOT}/ramped/not_physical") for path in clips)
    vis = offline()
    vz.replay(paper, robot, viewer=vis, mark_unphysical=False)
    assert not any("not_physical" in path for path in lowered_clips(vis))
