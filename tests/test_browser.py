"""Browser test: headless Chromium plays an exported meshcat replay and draws the robot.

Needs ``chromium`` and ``chromedriver`` (Debian packages ``chromium``, ``chromium-driver``;
``scripts/install_chromium.sh`` installs them) and selenium; skipped with the reason when
they are missing. The pages are opened from local files; the browser is started with no
network services (see ``CHROMIUM_FLAGS``).

Run as a script to regenerate the README picture::

    .venv/bin/python tests/test_browser.py docs/meshcat_replay.png
"""

from __future__ import annotations

import io
import os
import shutil
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from mm_pin import viz as vz
from mm_pin.laws.controller import FunctionController, ZeroTorque
from mm_pin.model.robot import MobileManipulator
from mm_pin.sim.simulator import SimResult, Simulator

Q0 = np.array([0.0, 0.0, 0.0, 0.0, 0.0, -1.0, 1.2])
NU0 = np.array([2.0, 1.5, 0.2, -0.2])
WINDOW = (1024, 640)

#: Flags for a hermetic headless Chromium with software WebGL. ``--disable-gpu`` plus
#: ANGLE's SwiftShader backend (``--use-angle=swiftshader``; Chromium >= 134 also wants
#: ``--enable-unsafe-swiftshader`` to allow it for WebGL) renders the meshcat page;
#: ``--use-gl=swiftshader`` instead gives a blank page with Chromium 156.
CHROMIUM_FLAGS: tuple[str, ...] = (
    "--headless=new",
    "--no-sandbox",  # required when running as root
    "--disable-gpu",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--disable-dev-shm-usage",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-default-apps",
    "--disable-extensions",
    "--no-first-run",
    "--no-default-browser-check",
    "--disable-quic",
    "--hide-scrollbars",
    "--force-device-scale-factor=1",
    f"--window-size={WINDOW[0]},{WINDOW[1]}",
)

#: Counts what the meshcat page has drawn so far (null before the viewer exists).
_SCENE_STATE_JS = """
if (typeof viewer === 'undefined') { return null; }
let meshes = 0, lines = 0;
viewer.scene.traverse(o => { if (o.isMesh) { meshes++; } else if (o.isLine) { lines++; } });
return {meshes: meshes, lines: lines, actions: viewer.animator.actions.length};
"""
#: Lines meshcat's default scene draws by itself (its grid and its axes).
_DEFAULT_LINES = 2

#: Show the animation at playback time arguments[0] in [s]. The actions must have been
#: played once to be applied (THREE's mixer only updates active actions), so play, pause
#: at once, then seek.
_SEEK_JS = "viewer.animator.play(); viewer.animator.pause(); viewer.animator.seek(arguments[0]);"

#: Render, then return after two more animation frames (the page is then on screen).
_RENDER_JS = """
const done = arguments[arguments.length - 1];
viewer.set_dirty();
requestAnimationFrame(() => requestAnimationFrame(() => done(true)));
"""


def _which(*names: str) -> str | None:
    for name in names:
        found = shutil.which(name)
        if found:
            return found
    return None


def chromium_paths() -> tuple[str | None, str | None]:
    """Paths of chromium and chromedriver (env ``CHROMIUM``, ``CHROMEDRIVER`` first)."""
    browser = os.environ.get("CHROMIUM") or _which("chromium", "chromium-browser", "google-chrome")
    driver = os.environ.get("CHROMEDRIVER") or _which("chromedriver")
    return browser, driver


def start_browser(user_data_dir: str) -> Any:
    """A headless Chromium under selenium, with a fresh profile in ``user_data_dir``."""
    from selenium import webdriver
    from selenium.webdriver.chrome.options import Options
    from selenium.webdriver.chrome.service import Service

    browser, driver = chromium_paths()
    options = Options()
    options.binary_location = str(browser)
    for flag in (*CHROMIUM_FLAGS, f"--user-data-dir={user_data_dir}"):
        options.add_argument(flag)
    # Both paths are explicit, so selenium never runs Selenium Manager (no download).
    drv = webdriver.Chrome(service=Service(executable_path=str(driver)), options=options)
    # --window-size sizes the window, not the page: fix the viewport to WINDOW exactly.
    metrics = {"width": WINDOW[0], "height": WINDOW[1], "deviceScaleFactor": 1, "mobile": False}
    drv.execute_cdp_cmd("Emulation.setDeviceMetricsOverride", metrics)
    return drv


def _wait_for(predicate: Callable[[], Any], timeout: float, what: str) -> Any:
    deadline = time.monotonic() + timeout
    value = None
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.05)
    raise AssertionError(f"timed out after {timeout} s waiting for {what} (last state {value!r})")


def expected_counts(viewer: Any) -> dict[str, int]:
    """Meshes, lines and animation clips the page must show, from the offline scene."""
    scene = viewer.window.scene()
    meshes = lines = 0
    for node in scene.values():
        obj = node["object"]
        if obj is None:
            continue
        kind = obj["object"]["object"]["type"]
        meshes += kind == "Mesh"
        lines += kind in ("Line", "LineSegments", "LineLoop")
    animation = scene[""]["animation"]
    actions = 0 if animation is None else len(animation["animations"])
    return {"meshes": meshes, "lines": _DEFAULT_LINES + lines, "actions": actions}


def load_page(driver: Any, path: Path, expected: dict[str, int], timeout: float = 20.0) -> None:
    """Open a local HTML file and wait until meshcat has drawn exactly ``expected``."""
    driver.get(path.resolve().as_uri())
    _wait_for(lambda: driver.execute_script(_SCENE_STATE_JS) == expected, timeout, f"the scene {expected}")
    driver.execute_async_script(_RENDER_JS)


def screenshot(driver: Any) -> np.ndarray:
    """The page as an RGB array (H, W, 3), uint8."""
    from PIL import Image

    driver.execute_async_script(_RENDER_JS)
    png = driver.get_screenshot_as_png()
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))


def differing_fraction(a: np.ndarray, b: np.ndarray, tol: int = 16) -> float:
    """Fraction of pixels whose channels differ by more than ``tol`` (of 255)."""
    assert a.shape == b.shape, (a.shape, b.shape)
    return float(np.mean(np.abs(a.astype(int) - b.astype(int)).max(axis=2) > tol))


def robot_coloured(image: np.ndarray) -> int:
    """Pixels of the robot's saturated URDF colours (blue link 1, orange link 2, red tip)."""
    r, g, b = (image[..., i].astype(int) for i in range(3))
    blue = (b - np.maximum(r, g)) > 60
    warm = ((r - b) > 90) & ((r - g) > 30)
    return int(np.count_nonzero(blue | warm))


def simulate(robot: MobileManipulator, duration: float, q0: np.ndarray = Q0) -> SimResult:
    return Simulator(robot).run(ZeroTorque(), q0, NU0, duration)


# ---------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def driver() -> Iterator[Any]:
    browser, chromedriver = chromium_paths()
    if browser is None or chromedriver is None:
        pytest.skip(
            f"headless Chromium not available (chromium: {browser}, chromedriver: {chromedriver}); "
            "run scripts/install_chromium.sh (apt-get install chromium chromium-driver)"
        )
    pytest.importorskip("selenium", reason="selenium is not installed (pip install -e '.[dev]')")
    profile = tempfile.mkdtemp(prefix="mm_pin_chromium_")
    drv = start_browser(profile)
    try:
        yield drv
    finally:
        drv.quit()
        shutil.rmtree(profile, ignore_errors=True)


@pytest.fixture(scope="module")
def robot() -> MobileManipulator:
    return MobileManipulator.from_urdf()


# ---------------------------------------------------------------------------- the test
def test_exported_replay_draws_the_robot(driver: Any, robot: MobileManipulator, tmp_path: Path) -> None:
    # Far from the world origin, which meshcat's camera always looks at: the replay must
    # still frame the robot.
    run = simulate(robot, 1.0, q0=np.array([6.0, 3.0, 0.5, 0.0, 0.0, -1.0, 1.2]))
    # Without traces, so that every pixel the robot page adds is the robot's.
    opts = vz.ReplayOptions(draw_traces=False, play=False)

    vis = vz.create_viewer(offline=True)
    rep = vz.replay(run, robot, viewer=vis, options=opts)
    page = tmp_path / "replay.html"
    page.write_text(rep.html(), encoding="utf-8")
    expected_robot = expected_counts(vis)
    assert expected_robot["meshes"] == len(rep.scenes[0].geometry_names) == robot.urdf_xml.count("<visual>") == 11

    # The same page (camera, background, ground, animation) without the robot.
    vis_empty = vz.create_viewer(offline=True)
    vz.replay(run, robot, viewer=vis_empty, options=opts)
    for name in rep.scenes[0].geometry_names:
        vis_empty[rep.scenes[0].node_path(name)].delete()
    empty_page = tmp_path / "empty_scene.html"
    empty_page.write_text(vis_empty.static_html(), encoding="utf-8")
    expected_empty = expected_counts(vis_empty)
    assert expected_empty["meshes"] == 0

    # meshcat's bare page: nothing set at all.
    bare_page = tmp_path / "bare.html"
    bare_page.write_text(vz.create_viewer(offline=True).static_html(), encoding="utf-8")

    t_start = time.monotonic()
    load_page(driver, page, expected_robot)
    shot_robot = screenshot(driver)
    # The animation drives the robot: at the playback time of frame k the tip node is
    # where keyframe k put it (checks meshcat's time base, k / fps).
    k = rep.n_frames // 2
    driver.execute_script(_SEEK_JS, float(rep.frame_times[k]))
    tip_path = ["meshcat", *rep.scenes[0].node_path("tip_0").split("/")]
    tip_js = driver.execute_script(
        f"const p = viewer.scene_tree.find({tip_path!r}).object.position; return [p.x, p.y, p.z];"
    )
    np.testing.assert_allclose(tip_js, rep.frame_transform(0, "tip_0", k)[:3, 3], atol=1e-6)
    np.testing.assert_allclose(tip_js[:2], robot.tip(run.q[rep.sample_indices[0][k]]), atol=1e-6)
    driver.execute_script(_SEEK_JS, float(rep.frame_times[-1]))
    shot_end = screenshot(driver)

    load_page(driver, empty_page, expected_empty)
    shot_empty = screenshot(driver)
    load_page(driver, bare_page, {"meshes": 0, "lines": _DEFAULT_LINES, "actions": 0})
    shot_bare = screenshot(driver)
    elapsed = time.monotonic() - t_start

    for name, image in (("robot", shot_robot), ("empty", shot_empty), ("end", shot_end)):
        save_png(tmp_path / f"{name}.png", image)
    h, w, _ = shot_robot.shape
    assert (w, h) == WINDOW
    # A non-blank canvas: many distinct colours, not one flat fill.
    n_colours = len(np.unique(shot_robot.reshape(-1, 3), axis=0))
    assert n_colours > 50 and shot_robot.std() > 5, (n_colours, shot_robot.std())

    diff_empty = differing_fraction(shot_robot, shot_empty)
    diff_bare = differing_fraction(shot_robot, shot_bare)
    diff_motion = differing_fraction(shot_robot, shot_end)
    coloured_robot, coloured_empty = robot_coloured(shot_robot), robot_coloured(shot_empty)
    print(
        f"\n[browser] {w}x{h}: differing pixels vs same page without robot {diff_empty:.4f}, "
        f"vs bare meshcat page {diff_bare:.4f}, frame 0 vs last frame {diff_motion:.4f}; "
        f"robot-coloured pixels {coloured_robot} (without robot {coloured_empty}); "
        f"{n_colours} colours; pages loaded and shot in {elapsed:.1f} s"
    )
    assert diff_empty > 0.01, f"only {diff_empty:.4%} of pixels change when the robot is drawn"
    assert diff_motion > 0.002, f"the last frame differs from the first in only {diff_motion:.4%} of pixels"
    assert coloured_robot > 500 and coloured_empty * 5 < coloured_robot, (coloured_robot, coloured_empty)


def test_exported_replay_plays_by_itself(driver: Any, robot: MobileManipulator, tmp_path: Path) -> None:
    """With the default ``play=True`` the page starts the animation on load, offline."""
    run = simulate(robot, 1.0)
    vis = vz.create_viewer(offline=True)
    rep = vz.replay(run, robot, viewer=vis, draw_traces=False)
    page = tmp_path / "playing.html"
    page.write_text(rep.html(), encoding="utf-8")
    load_page(driver, page, expected_counts(vis))
    tip_path = ["meshcat", *rep.scenes[0].node_path("tip_0").split("/")]
    start = rep.frame_transform(0, "tip_0", 0)[:3, 3]

    def moved() -> float:
        p = driver.execute_script(
            "const p = viewer.scene_tree.find(arguments[0]).object.position; return [p.x, p.y, p.z];", tip_path
        )
        return float(np.linalg.norm(np.subtract(p, start))) > 0.02  # 2 cm along a 24 cm path

    _wait_for(moved, 5.0, "the tip to move while the animation plays")


def save_png(path: Path, image: np.ndarray) -> None:
    from PIL import Image

    Image.fromarray(image).save(path)


# ---------------------------------------------------------------------------- README picture
def save_readme_picture(target: Path) -> Path:
    """Two runs (open loop, and with wheel and joint damping as a ghost) at their last frame."""
    robot = MobileManipulator.from_urdf()
    free = simulate(robot, 6.0)
    damping = np.array([0.5, 0.5, 0.05, 0.05])
    damped = Simulator(robot).run(FunctionController(lambda t, y: -damping * y.nu, name="damped"), Q0, NU0, 6.0)
    # Illustrative reference paths: straight ahead from the start.
    start_F, start_E = robot.point_F(Q0), robot.tip(Q0)
    ref_F = np.array([start_F, start_F + np.array([1.5, 0.0])])
    ref_E = np.array([start_E, start_E + np.array([1.5, 0.0])])
    vis = vz.create_viewer(offline=True)
    rep = vz.replay([free, damped], robot, viewer=vis, reference_F=ref_F, reference_tip=ref_E, play=False)
    with tempfile.TemporaryDirectory() as tmp:
        page = Path(tmp) / "readme.html"
        page.write_text(rep.html(), encoding="utf-8")
        drv = start_browser(str(Path(tmp) / "profile"))
        try:
            load_page(drv, page, expected_counts(vis))
            drv.execute_script(_SEEK_JS, float(rep.frame_times[-1]))
            image = screenshot(drv)
        finally:
            drv.quit()
    save_png(target, image)
    return target


if __name__ == "__main__":  # pragma: no cover
    out = Path(sys.argv[1] if len(sys.argv) > 1 else "docs/meshcat_replay.png")
    print(save_readme_picture(out))
