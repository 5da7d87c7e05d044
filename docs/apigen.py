"""The API reference's pages, generated from the package: one page per public module, each name once.

A public module is one of ``mm_pin``'s (no path component starting with ``_``); its public
names are its ``__all__``, or, without one, the names without a leading ``_`` it defines.
Every public name is documented exactly once, on the page of the module that *defines* it
(a class's or function's ``__module__``; a constant's assignment in the module's source),
and the page of ``mm_pin`` itself lists its names with a link to each.
``docs/conf.py`` writes the pages into ``docs/api/`` before every build; ``tests/test_docs.py``
checks that every public name has its place.

    python docs/apigen.py      # writes docs/api/ (the build does it too)
"""

from __future__ import annotations

import ast
import importlib
import inspect
import pkgutil
import typing
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType

import mm_pin

HERE = Path(__file__).resolve().parent
OUT = HERE / "api"

#: Modules that are not part of the library's API.
SKIPPED: tuple[str, ...] = ()


@dataclass(frozen=True)
class Entry:
    """One documented name: ``kind`` is ``class``, ``function``, ``exception`` or ``data``."""

    module: str
    name: str
    kind: str

    @property
    def target(self) -> str:
        return f"{self.module}.{self.name}"


def public_modules() -> list[ModuleType]:
    """Every public module of mm_pin, in name order (``mm_pin`` first)."""
    names = ["mm_pin"]
    for info in pkgutil.walk_packages(mm_pin.__path__, "mm_pin."):
        if any(part.startswith("_") for part in info.name.split(".")[1:]) or info.name in SKIPPED:
            continue
        names.append(info.name)
    return [importlib.import_module(n) for n in sorted(set(names))]


def public_names(module: ModuleType) -> list[str]:
    """``__all__``, or, where a module has none, the names without a leading ``_`` that it defines."""
    if hasattr(module, "__all__"):
        return list(module.__all__)
    assigned = _assigned(module)
    out = []
    for name, obj in vars(module).items():
        if name.startswith("_") or inspect.ismodule(obj):
            continue
        kind = _kind(obj)
        if (kind != "data" and getattr(obj, "__module__", None) == module.__name__) or (
            kind == "data" and name in assigned
        ):
            out.append(name)
    return out


def _assigned(module: ModuleType) -> set[str]:
    """The names a module's own source assigns at its top level."""
    try:
        tree = ast.parse(inspect.getsource(module))
    except (OSError, TypeError):
        return set()
    out: set[str] = set()
    todo = list(tree.body)
    while todo:
        node = todo.pop()
        if isinstance(node, (ast.If, ast.Try, ast.With)):  # assignments under a guard: try/except ImportError
            todo += [*node.body, *getattr(node, "orelse", []), *getattr(node, "finalbody", [])]
            todo += [n for handler in getattr(node, "handlers", []) for n in handler.body]
            continue
        if isinstance(node, ast.Assign):
            targets = list(node.targets)
        elif isinstance(node, (ast.AnnAssign, ast.AugAssign)):
            targets = [node.target]
        else:
            continue
        while targets:
            t = targets.pop()
            if isinstance(t, ast.Name):
                out.add(t.id)
            elif isinstance(t, (ast.Tuple, ast.List)):  # a, b = ...
                targets += t.elts
    return out


def _kind(obj: object) -> str:
    """``class``, ``exception``, ``function`` (a routine, or a numba dispatcher's) or ``data`` (type aliases too)."""
    if inspect.isclass(obj):
        return "exception" if issubclass(obj, BaseException) else "class"
    if inspect.isroutine(obj) or inspect.isfunction(getattr(obj, "py_func", None)):
        return "function"
    return "data"  # constants, and aliases such as NDArray[np.float64] or Callable[..., X] (callable, not routines)


def entries(module: ModuleType) -> list[Entry]:
    """The public names that ``module`` defines (documented on its page), in :func:`public_names` order."""
    assigned = _assigned(module)
    out = []
    for name in public_names(module):
        obj = getattr(module, name)
        kind = _kind(obj)
        home = getattr(obj, "__module__", None) if kind != "data" else None
        if (kind != "data" and home == module.__name__) or (kind == "data" and name in assigned):
            out.append(Entry(module.__name__, name, kind))
    return out


def documented() -> dict[int | str, Entry]:
    """Where each public object is documented: by ``id`` for classes and functions, by ``module.name`` for data."""
    places: dict[int | str, Entry] = {}
    for module in public_modules():
        for e in entries(module):
            obj = getattr(module, e.name)
            places[e.target if e.kind == "data" else id(obj)] = e
    return places


def home_of(module: ModuleType, name: str, places: dict[int | str, Entry]) -> Entry | None:
    """The entry that documents ``module.name`` (a re-export's defining module), or None."""
    obj = getattr(module, name)
    if _kind(obj) != "data":
        return places.get(id(obj))
    if f"{module.__name__}.{name}" in places:
        return places[f"{module.__name__}.{name}"]
    for key, e in places.items():  # a re-exported constant: the module that assigns it and exports it
        if isinstance(key, str) and e.name == name and getattr(importlib.import_module(e.module), name) is obj:
            return e
    return None


def _shadowed(module: ModuleType) -> bool:
    """Whether the package's attribute of the module's name is something else (``mm_pin.stability.linearise``)."""
    package, _, name = module.__name__.rpartition(".")
    return bool(package) and getattr(importlib.import_module(package), name, module) is not module


def _is_alias(value: object) -> bool:
    """Whether ``value`` is a type alias (``NDArray[np.float64]``, ``Callable[..., X]``, ``int | None``)."""
    return typing.get_origin(value) is not None


def _alias_text(value: object) -> str:
    """The alias as written in annotations, without the ``typing.`` prefixes."""
    return repr(value).replace("typing.", "").replace("collections.abc.", "")


def _title(text: str, mark: str = "=") -> str:
    return f"{text}\n{mark * len(text)}\n"


def page(module: ModuleType, places: dict[int | str, Entry]) -> str:
    """The reST of one module's page."""
    lines = [_title(f"``{module.__name__}``"), f".. automodule:: {module.__name__}", "   :no-members:"]
    if _shadowed(module):
        lines.append("   :no-index:")  # its dotted name is also its package's function of the same name
    lines.append("")
    own = entries(module)
    for e in own:
        value = getattr(module, e.name)
        if e.kind == "data" and _is_alias(value):  # autodoc cannot format a generic alias: say what it is
            # the module is current (automodule): the short name, or Sphinx would prefix it twice
            lines += [
                f".. py:data:: {e.name}",
                "   :module: " + e.module,
                "",
                f"   Type alias: ``{_alias_text(value)}``.",
                "",
            ]
            continue
        directive = {"class": "autoclass", "exception": "autoexception", "function": "autofunction"}.get(
            e.kind, "autodata"
        )
        lines.append(f".. {directive}:: {e.target}")
        if e.kind in ("class", "exception"):
            lines += ["   :members:", "   :show-inheritance:"]
        if e.kind == "data":
            lines.append("   :no-value:")
        lines.append("")
    others = [n for n in public_names(module) if n not in {e.name for e in own}]
    if others:
        lines += [_title("Also here", "-"), ".. list-table::", "   :widths: 30 70", ""]
        for name in others:
            home = home_of(module, name, places)
            assert home is not None, f"{module.__name__}.{name} is documented nowhere"
            lines += [f"   * - ``{name}``", f"     - :py:obj:`{home.target}`"]
        lines.append("")
    return "\n".join(lines)


def write(out: Path = OUT) -> list[Path]:
    """Write every module's page and the index into ``out``; return the pages written."""
    out.mkdir(parents=True, exist_ok=True)
    places = documented()
    modules = public_modules()
    written = []
    for module in modules:
        path = out / f"{module.__name__}.rst"
        text = page(module, places)
        if not path.exists() or path.read_text() != text:  # unchanged pages keep their time: no rebuild
            path.write_text(text)
        written.append(path)
    index = [
        _title("API reference"),
        "Every public name, on the page of the module that defines it (``mm_pin`` itself lists",
        "the names it re-exports, with a link to each). Generated from the docstrings by",
        "``docs/apigen.py``.",
        "",
        ".. toctree::",
        "   :maxdepth: 1",
        "",
        *[f"   {m.__name__}" for m in modules],
        "",
    ]
    text = "\n".join(index)
    if not (out / "index.rst").exists() or (out / "index.rst").read_text() != text:
        (out / "index.rst").write_text(text)
    keep = {p.name for p in written} | {"index.rst"}
    for stale in out.glob("*.rst"):
        if stale.name not in keep:
            stale.unlink()
    return written


if __name__ == "__main__":
    for p in write():
        print(p.relative_to(HERE.parent))
