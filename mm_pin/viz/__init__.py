"""Visualisation of the mobile manipulator.

:mod:`mm_pin.viz.meshcat` replays simulated runs in meshcat (Pinocchio's
``MeshcatVisualizer`` and meshcat's animation API), exports them as self-contained HTML
pages and streams poses live during a simulation. Nothing here opens a browser.
"""

from __future__ import annotations

from mm_pin.viz.meshcat import (
    LiveOptions,
    LiveViewer,
    OfflineWindow,
    Replay,
    ReplayOptions,
    RobotVisual,
    create_viewer,
    export_html,
    is_offline,
    replay,
    shutdown_viewer,
)

__all__ = [
    "LiveOptions",
    "LiveViewer",
    "OfflineWindow",
    "Replay",
    "ReplayOptions",
    "RobotVisual",
    "create_viewer",
    "export_html",
    "is_offline",
    "replay",
    "shutdown_viewer",
]
