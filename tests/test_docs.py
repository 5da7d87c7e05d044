"""The manual: every public name has one place in the API reference, and it builds without a warning."""

from __future__ import annotations

import importlib
import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "docs"))

import apigen  # noqa: E402


def test_every_public_name_is_documented_once_where_it_is_defined() -> None:
    """Each name of each public module (its __all__, else what it defines) resolves to one documented entry."""
    places = apigen.documented()
    targets = [e.target for e in places.values()]
    assert len(targets) == len(set(targets))
    modules = apigen.public_modules()
    assert {m.__name__ for m in modules} >= {"mm_pin", "mm_pin.plants.rolling", "mm_pin.stability.margins"}
    missing = [
        f"{m.__name__}.{name}"
        for m in modules
        for name in apigen.public_names(m)
        if apigen.home_of(m, name, places) is None
    ]
    assert missing == []
    # mm_pin's own names are all re-exports, each linked to the module that defines it
    top = importlib.import_module("mm_pin")
    for name in top.__all__:
        home = apigen.home_of(top, name, places)
        assert home is not None and home.module != "mm_pin"
        assert getattr(importlib.import_module(home.module), name) is getattr(top, name)


def test_type_aliases_and_guarded_constants_are_documented_where_they_are_assigned() -> None:
    """Names the generator once dropped: aliases (callable, not routines), a constant assigned under try/except."""
    places = {e.target for e in apigen.documented().values()}
    expected = {
        "mm_pin.validation.FloatArray",
        "mm_pin.laws.protocol.StepFunction",
        "mm_pin.plants.base.DisturbanceFn",
        "mm_pin.plants.compiled.IMPORT_ERROR",
        "mm_pin.plants.slip.MAX_STIFFNESS",
    }
    assert expected <= places, sorted(expected - places)


def test_a_private_helper_is_not_a_public_name() -> None:
    from mm_pin.experiments import support

    names = apigen.public_names(support)
    assert "load_history" in names and "_computed_loads" not in names
    assert "FloatArray" not in names  # imported there, documented where it is assigned (mm_pin.validation)


@pytest.mark.skipif(importlib.util.find_spec("sphinx") is None, reason="sphinx is not installed (the docs extra)")
def test_the_manual_builds_without_a_warning_and_indexes_every_public_name(tmp_path: Path) -> None:
    """`make docs`'s build (every warning an error), then its inventory holds every documented entry."""
    out = tmp_path / "html"
    done = subprocess.run(
        [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-E", "-q", "-b", "html", "docs", str(out)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=False,
    )
    assert done.returncode == 0, done.stderr[-4000:]
    from sphinx.util.inventory import InventoryFile

    with open(out / "objects.inv", "rb") as f:
        inventory = InventoryFile.load(f, "", lambda base, uri: uri)
    indexed = {name for kind, objects in inventory.items() if kind.startswith("py:") for name in objects}
    unindexed = sorted(e.target for e in apigen.documented().values() if e.target not in indexed)
    assert unindexed == []
    for page in ("index", "simulation", "cli", "configuration", "examples", "api/mm_pin"):
        assert (out / f"{page}.html").exists(), page
    assert "mm-pin simulate" in (out / "cli.html").read_text()


def _python_blocks(path: Path) -> list[str]:
    """The ```python blocks of a Markdown file, in order."""
    blocks, block, inside = [], [], False
    for line in path.read_text(encoding="utf-8").splitlines():
        if line.startswith("```python"):
            inside, block = True, []
        elif line.startswith("```") and inside:
            inside = False
            blocks.append("\n".join(block))
        elif inside:
            block.append(line)
    return blocks


@pytest.mark.parametrize("page", ["README.md", "docs/simulation.md", "docs/stability.md"])
def test_the_self_contained_snippets_of_the_pages_run(page: str, tmp_path: Path) -> None:
    """Every ```python block that is whole (no '...' in its code left for the reader) runs as printed, in a fresh
    process."""
    blocks = [b for b in _python_blocks(ROOT / page) if not any("..." in line.split("#")[0] for line in b.splitlines())]
    assert blocks, f"{page} has no whole python block"
    for block in blocks:
        done = subprocess.run([sys.executable, "-c", block], capture_output=True, text=True, cwd=tmp_path, timeout=300)
        assert done.returncode == 0, f"{page}:\n{block}\n{done.stderr[-2000:]}"


def test_every_relative_link_of_the_readme_and_the_guide_names_a_file_of_the_repository() -> None:
    """The README once cited PARAMETERS.md twelve times, a file the repository does not have."""
    import re

    pages = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
    broken = []
    for page in pages:
        for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", page.read_text(encoding="utf-8")):
            if "://" in target or target.startswith("mailto:"):
                continue
            if not (page.parent / target).exists():
                broken.append(f"{page.relative_to(ROOT)}: {target}")
    assert broken == []
    cited = [p.name for p in pages if "PARAMETERS.md" in p.read_text(encoding="utf-8")]
    assert cited == []
