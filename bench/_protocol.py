"""What the benchmarks share: the repeat/min timing protocol, the text table and the JSON output.

Not a test and not part of the package: imported by the scripts next to it (``python bench/…``).
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

#: The clocks a benchmark may time with: this process's CPU time, or wall time.
CLOCKS: dict[str, Callable[[], float]] = {"cpu": time.process_time, "wall": time.perf_counter}


def min_per_call(
    fn: Callable[[], object], n: int, repeats: int, clock: Callable[[], float] = time.perf_counter
) -> float:
    """Minimum over ``repeats`` of the mean time of ``n`` back-to-back calls of ``fn``, in [s] of ``clock``.

    ``n // 10`` calls (at least one) warm up first.
    """
    for _ in range(max(1, n // 10)):
        fn()
    best = float("inf")
    for _ in range(repeats):
        t0 = clock()
        for _ in range(n):
            fn()
        best = min(best, (clock() - t0) / n)
    return best


def render(rows: Sequence[tuple[str, str]]) -> str:
    """(name, value) rows as a fixed-width text table."""
    width = max(len(name) for name, _ in rows)
    return "\n".join(f"{name:<{width}}  {value}" for name, value in rows)


def write_json(path: Path | None, report: dict[str, Any]) -> None:
    """Write ``report`` as indented JSON to ``path`` (nothing when ``path`` is None)."""
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(report, indent=2) + "\n", encoding="utf-8")


def environment() -> dict[str, str]:
    """The date, machine and versions a report was measured with."""
    import platform

    import numpy as np
    import pinocchio as pin

    return {
        "date": time.strftime("%Y-%m-%d"),
        "machine": platform.platform(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "pinocchio": pin.__version__,
    }
