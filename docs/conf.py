"""Sphinx configuration of mm_pin's manual: ``make docs`` builds it into ``docs/_build/html``.

Sphinx with numpydoc (the docstrings are numpy style) and MyST (the guide's pages are
Markdown), the pattern of python-control, SciPy and scikit-learn: the API reference is
generated from the docstrings by ``docs/apigen.py`` before every build.
"""

from __future__ import annotations

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import apigen  # noqa: E402
from docutils import nodes  # noqa: E402
from docutils.parsers.rst import Directive  # noqa: E402

import mm_pin  # noqa: E402

project = "mm_pin"
author = "the mm_pin developers"
copyright = "2026, the mm_pin developers"
release = getattr(mm_pin, "__version__", "")

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.mathjax",
    "sphinx.ext.viewcode",
    "numpydoc",
    "myst_parser",
]
source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
exclude_patterns = ["_build", "README.md"]
myst_enable_extensions = ["dollarmath", "amsmath"]
myst_heading_anchors = 3

autodoc_member_order = "bysource"
autodoc_typehints = "signature"
autodoc_default_options = {"undoc-members": True}
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False

html_theme = "furo"
html_title = "mm_pin"


def _generate_api(app: object) -> None:
    apigen.write(HERE / "api")


class CliHelp(Directive):
    """``{cli-help} [command]``: the ``--help`` of ``mm-pin`` (or of one command), from its parser."""

    optional_arguments = 1

    def run(self) -> list[nodes.Node]:
        import argparse

        from mm_pin.cli.program import build_parser

        parser = build_parser()
        if self.arguments:
            sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
            parser = sub.choices[self.arguments[0]]
        text = parser.format_help()
        return [nodes.literal_block(text, text, language="text")]


def setup(app: object) -> None:
    app.connect("builder-inited", _generate_api)  # type: ignore[attr-defined]
    app.add_directive("cli-help", CliHelp)  # type: ignore[attr-defined]
