"""Visualisation of the mobile manipulator.

Meshcat, on Pinocchio's ``MeshcatVisualizer`` and meshcat's animation API; nothing there
opens a browser:

* :mod:`mm_pin.viz.viewer`: meshcat viewers, offline (in process, no socket) or on
  meshcat's server (:mod:`mm_pin.viz.server`) started on loopback.
* :mod:`mm_pin.viz.visual`: one robot's visual geometry (its URDF meshes resolved) in a
  viewer.
* :mod:`mm_pin.viz.replays`: replays of simulated runs as meshcat animations and
  self-contained HTML exports.
* :mod:`mm_pin.viz.live`: a live view during a simulation.

Matplotlib: :mod:`mm_pin.viz.plots`, :mod:`mm_pin.viz.report`, figures and reports.

The meshcat names below are importable from here (``from mm_pin.viz import replay``);
they are loaded on first use, so importing the plotting modules does not load meshcat.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # pragma: no cover
    from mm_pin.viz.live import LiveOptions, LiveViewer
    from mm_pin.viz.replays import Replay, ReplayOptions, export_html, replay
    from mm_pin.viz.viewer import OfflineWindow, create_viewer, is_offline, shutdown_viewer
    from mm_pin.viz.visual import RobotVisual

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
#: The module that defines each meshcat name of ``__all__``.
_MESHCAT_NAMES = {
    "LiveOptions": "mm_pin.viz.live",
    "LiveViewer": "mm_pin.viz.live",
    "OfflineWindow": "mm_pin.viz.viewer",
    "Replay": "mm_pin.viz.replays",
    "ReplayOptions": "mm_pin.viz.replays",
    "RobotVisual": "mm_pin.viz.visual",
    "create_viewer": "mm_pin.viz.viewer",
    "export_html": "mm_pin.viz.replays",
    "is_offline": "mm_pin.viz.viewer",
    "replay": "mm_pin.viz.replays",
    "shutdown_viewer": "mm_pin.viz.viewer",
}


def __getattr__(name: str) -> Any:
    if name in _MESHCAT_NAMES:
        return getattr(importlib.import_module(_MESHCAT_NAMES[name]), name)
    raise AttributeError(f"module 'mm_pin.viz' has no attribute {name!r}")
