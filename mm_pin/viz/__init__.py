"""Visualisation of the mobile manipulator.

* :mod:`mm_pin.viz.meshcat`: replays of simulated runs in meshcat (Pinocchio's
  ``MeshcatVisualizer`` and meshcat's animation API), self-contained HTML exports and a
  live view during a simulation. Nothing there opens a browser.
* :mod:`mm_pin.viz.plots`, :mod:`mm_pin.viz.report`: matplotlib figures and reports.

The meshcat names below are importable from here (``from mm_pin.viz import replay``);
they are loaded on first use, so importing the plotting modules does not load meshcat.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # pragma: no cover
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
_MESHCAT_NAMES = frozenset(__all__)


def __getattr__(name: str) -> Any:
    if name in _MESHCAT_NAMES:
        return getattr(importlib.import_module("mm_pin.viz.meshcat"), name)
    raise AttributeError(f"module 'mm_pin.viz' has no attribute {name!r}")
