"""The progress bar of ``mm-pin simulate`` and ``mm-pin compare``: simulated seconds, on a terminal only."""

from __future__ import annotations

import shutil
import sys
from collections.abc import Sequence
from typing import TYPE_CHECKING, TextIO

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from mm_pin.validation import FloatArray

#: Simulator callback period in plant steps of a progress bar alone.
PROGRESS_EVERY = 100
#: A progress bar appears only once a run has taken this long (wall-clock seconds).
PROGRESS_DELAY_S = 1.0


def progress_enabled(quiet: bool, stream: TextIO | None = None) -> bool:
    """Whether to draw a progress bar: not with ``--quiet``, and only on a terminal."""
    if quiet:
        return False
    stream = sys.stderr if stream is None else stream
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError, OSError):
        return False


class Progress:
    """A tqdm bar over the simulated seconds of one or several consecutive runs.

    It is a simulator callback (``progress(t, q, nu)``); a time smaller than the last one
    seen (times grow within a run) means the next run has started. The bar is drawn on ``file`` only once
    ``delay`` wall-clock seconds have passed, so short runs print nothing.

    Parameters
    ----------
    durations : sequence of float
        Simulated duration in [s] of each run, in the order they will run.
    desc : str
        Label left of the bar.
    file : text stream, optional
        Where to draw (default ``sys.stderr``).
    delay : float, optional
        Wall-clock seconds before the bar appears.
    """

    def __init__(
        self, durations: Sequence[float], desc: str, *, file: TextIO | None = None, delay: float = PROGRESS_DELAY_S
    ) -> None:
        from tqdm import tqdm

        self._durations = [float(d) for d in durations]
        self.total = float(sum(self._durations))
        self._run = 0
        self._base = 0.0
        self._last_t = -np.inf
        self.bar = tqdm(
            total=self.total,
            desc=desc,
            file=sys.stderr if file is None else file,
            delay=delay,
            leave=False,
            ncols=min(shutil.get_terminal_size((100, 24)).columns, 120) or 100,
            bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.1f}/{total:.1f} s simulated [{elapsed}<{remaining}]",
        )

    def __call__(self, t: float, q: FloatArray | None = None, nu: FloatArray | None = None) -> None:
        if t <= self._last_t and self._run < len(self._durations) - 1:
            self._base += self._durations[self._run]
            self._run += 1
        self._last_t = t
        position = min(self._base + float(t), self.total)
        if position > self.bar.n:
            self.bar.update(position - self.bar.n)

    def close(self) -> None:
        """Remove the bar."""
        self.bar.close()
