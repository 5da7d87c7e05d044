"""The paper's figures 7-10 and the metrics table, written to a folder."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt

from mm_pin.errors import InvalidInputError, ResultExistsError
from mm_pin.experiments.compare import ComparisonTable
from mm_pin.experiments.metrics import track_errors
from mm_pin.files import write_bytes, write_file
from mm_pin.model.robot import MobileManipulator
from mm_pin.references.base import TaskReference
from mm_pin.viz.plots import afc_estimate_figure, loads_figure, path_figure, track_error_figure

FIGURES = {
    "none": ("fig7_no_disturbance.png", "Track errors without disturbance (fig. 7a-b)"),
    "vibration": ("fig8_vibration.png", "Track errors with vibration (figs. 7c-d, 8)"),
    "impact": ("fig9_impact.png", "Track errors with impacts (fig. 9)"),
}


def report_files(out_dir: str | Path, scenarios: Sequence[str]) -> list[Path]:
    """The files :func:`write_report` writes into ``out_dir`` for these scenario names."""
    folder = Path(out_dir)
    planned = [folder / "metrics.md", folder / "fig10_path.png", folder / "afc_estimate_vibration.png"]
    planned += [folder / f"loads_{s}.png" for s in scenarios]
    return planned + [folder / FIGURES[s][0] for s in scenarios if s in FIGURES]


def write_report(
    table: ComparisonTable,
    robot: MobileManipulator,
    reference: TaskReference,
    out_dir: str | Path,
    *,
    overwrite: bool = False,
) -> list[Path]:
    """Write ``metrics.md``, figs. 7-10, the AFC estimate and the loads per scenario into ``out_dir``; return the paths.

    Raises
    ------
    ResultExistsError
        A file to be written exists and ``overwrite`` is False.
    """
    folder = Path(out_dir)
    folder.mkdir(parents=True, exist_ok=True)
    scenarios = list(dict.fromkeys(s for _, s in table.results))
    planned = report_files(folder, scenarios)
    folders = [p for p in planned if p.is_dir()]
    if folders:
        raise InvalidInputError(f"{str(folders[0])!r} is a folder; the report writes a file of that name there")
    existing = [p for p in planned if os.path.lexists(p)]
    if existing and not overwrite:
        raise ResultExistsError(f"{str(existing[0])!r} exists; pass overwrite=True (or --force) to replace it")
    for path in existing:  # overwrite=True: a figure this table cannot redraw must not survive from a former run
        path.unlink()
    written = []
    md = folder / "metrics.md"
    text = (
        f"Metrics after a settling window of {table.rows[0].settle_s:g} s (gains: {table.gains}).\n\n"
        + table.to_markdown()
        + "\n"
    )
    write_bytes(md, text.encode("utf-8"), overwrite=overwrite)
    written.append(md)
    for scenario in scenarios:
        if scenario not in FIGURES:
            continue
        runs = {c: r for (c, s), r in table.results.items() if s == scenario and not r.diverged}
        if not runs:
            continue
        errors = {c: track_errors(robot, r, reference, stride=5) for c, r in runs.items()}
        until = {row.controller: row.physical_until_s for row in table.rows if row.disturbance == scenario}
        name, title = FIGURES[scenario]
        fig = track_error_figure(errors, title, physical_until=until)
        save_figure(fig, folder / name, overwrite=overwrite)
        plt.close(fig)
        written.append(folder / name)
    for scenario in scenarios:
        runs = {c: r for (c, s), r in table.results.items() if s == scenario and len(r) > 1}
        if runs:
            fig = loads_figure(robot, runs, f"Loads and validity: {scenario}")
            save_figure(fig, folder / f"loads_{scenario}.png", overwrite=overwrite)
            plt.close(fig)
            written.append(folder / f"loads_{scenario}.png")
    path_runs = {c: r for (c, s), r in table.results.items() if s == "none" and not r.diverged}
    if path_runs:
        fig = path_figure(robot, path_runs, reference)
        save_figure(fig, folder / "fig10_path.png", overwrite=overwrite)
        plt.close(fig)
        written.append(folder / "fig10_path.png")
    afc = table.results.get(("rac-afc", "vibration"))
    if afc is not None and not afc.diverged:
        fig = afc_estimate_figure(afc)
        save_figure(fig, folder / "afc_estimate_vibration.png", overwrite=overwrite)
        plt.close(fig)
        written.append(folder / "afc_estimate_vibration.png")
    return written


def save_figure(fig: Any, target: Path, *, overwrite: bool = False, dpi: int = 110) -> Path:
    """Write a matplotlib figure as PNG through :func:`mm_pin.files.write_file` (never half a file)."""
    return write_file(target, lambda handle: fig.savefig(handle, format="png", dpi=dpi), overwrite=overwrite)


def claim_output_dir(path: str | Path, force: bool) -> Path:
    """Create ``path`` for a script's output; refuse a non-empty folder unless ``force``.

    Raises
    ------
    ResultExistsError
        The folder holds files and ``force`` is False.
    """
    folder = Path(path)
    if folder.is_dir() and any(folder.iterdir()) and not force:
        raise ResultExistsError(f"{str(folder)!r} already holds results; pass --force to overwrite them")
    folder.mkdir(parents=True, exist_ok=True)
    return folder
