"""The package's structure: no import circle, no private name read across modules, no robot size in the loop code.

Read statically from the sources (every import counts: module level, inside functions and
under ``TYPE_CHECKING``), so that a circle cannot hide behind a lazy import.
"""

from __future__ import annotations

import ast
import re
from collections import defaultdict
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "mm_pin"
CSRC = PACKAGE.parent / "csrc"
#: The compiled extension: a private module by nature, imported by its one bridge.
EXTENSION = "mm_pin._closed_loop"


def _modules() -> dict[str, Path]:
    out = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = path
    return out


def _imports(name: str, path: Path, modules: dict[str, Path]) -> list[tuple[str, list[str], int]]:
    """(imported module, names taken from it, line) of every import statement in the module."""
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            names = [a.name for a in node.names]
            for a in names:  # "from pkg import module" imports that module
                if f"{target}.{a}" in modules or f"{target}.{a}" == EXTENSION:
                    out.append((f"{target}.{a}", [], node.lineno))
            out.append((target, [a for a in names if f"{target}.{a}" not in modules], node.lineno))
        elif isinstance(node, ast.Import):
            out += [(a.name, [], node.lineno) for a in node.names]
    return out


def _graph() -> dict[str, set[str]]:
    modules = _modules()
    graph: dict[str, set[str]] = defaultdict(set)
    for name, path in modules.items():
        for target, _, _ in _imports(name, path, modules):
            if target in modules and target != name and not name.startswith(target + "."):
                graph[name].add(target)
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(set(graph) | {w for ws in graph.values() for w in ws}):
        if v not in index:
            visit(v)
    return out


def test_the_import_graph_has_no_circle() -> None:
    graph = _graph()
    assert sum(len(v) for v in graph.values()) > 100  # the graph was read
    assert _cycles(graph) == []


def test_the_cycle_finder_finds_a_circle() -> None:
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_no_private_name_is_read_across_modules() -> None:
    """``from mm_pin.x import _y`` and ``module._y`` on an imported mm_pin module (the extension aside)."""
    modules = _modules()
    found = []
    for name, path in modules.items():
        bound: dict[str, str] = {}  # local names of imported mm_pin modules
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if (isinstance(node, ast.ImportFrom) and (node.module or "").startswith("mm_pin")) or (
                isinstance(node, ast.ImportFrom) and node.level
            ):
                for target, names, line in _imports(name, path, modules):
                    found += [
                        f"{name}:{line} imports {target}.{n}"
                        for n in names
                        if n.startswith("_") and f"{target}.{n}" != EXTENSION
                    ]
                for a in node.names:
                    module = f"{node.module}.{a.name}" if node.module else a.name
                    if module in modules:
                        bound[a.asname or a.name] = module
        for node in ast.walk(tree):
            if (
                isinstance(node, ast.Attribute)
                and isinstance(node.value, ast.Name)
                and node.value.id in bound
                and node.attr.startswith("_")
                and not node.attr.startswith("__")
            ):
                found.append(f"{name}:{node.lineno} reads {bound[node.value.id]}.{node.attr}")
    assert sorted(set(found)) == []


def test_no_other_object_s_private_attribute_is_touched() -> None:
    """``obj._name`` for any obj but self/cls: what one class keeps to itself no other module writes or reads."""
    pattern = re.compile(r"\b(?!self\b|cls\b)([a-z_][a-z0-9_]*)\._([a-z][a-z0-9_]*)\b")
    found = []
    for name, path in _modules().items():
        for i, line in enumerate(path.read_text().splitlines(), start=1):
            code = line.split("#", 1)[0]
            if code.strip().startswith(('"', "'")) or "``" in code:
                continue
            for match in pattern.finditer(code):
                if f"{match.group(1)}._{match.group(2)}" == "mm_pin._closed_loop":
                    continue
                found.append(f"{name}:{i}: {match.group(0)}")
    assert found == []


def test_no_robot_size_is_written_into_the_loop_or_the_laws() -> None:
    """The compiled loop and the laws take every size from the Layout: no fixed-size Eigen type, no size constant.

    One exception, which the issue allows where it measurably pays: the packaged robot's sizes as the
    one fixed instantiation of the hot arithmetic (``PackagedSizes``), declared once, beside the
    dynamic one every robot can run on.
    """
    units = sorted(CSRC.glob("*.[ch]pp"))
    assert {path.name for path in units} >= {"closed_loop.cpp", "pinocchio_calls.cpp", "loop_joints.hpp"}
    source = "\n".join(path.read_text() for path in units)
    # (a joint collection's Options, Pinocchio's storage-order flags, is no size)
    assert not re.search(r"constexpr\s+(int|long|std::size_t|Eigen::Index)\s+(?!Options\b)", source)
    instantiations = re.findall(r"using\s+(\w+)\s*=\s*Sizes<([^>]*)>;", source)
    assert instantiations == [("AnySizes", "Eigen::Dynamic, Eigen::Dynamic"), ("PackagedSizes", "7, 4")]
    assert source.count("Sizes<") == 2  # no other instantiation
    # fixed sizes only of physical space: the ground plane (2), 3-D vectors and rotations, 6-D twists
    sizes = re.findall(r"Matrix<double,\s*(\d+),\s*(\d+)>", source)
    sizes += [(d, d) for d in re.findall(r"(?:Vector|Matrix)(\d)d\b", source)]
    assert sizes and {int(d) for pair in sizes for d in pair} <= {1, 2, 3, 6}, sorted(set(sizes))
    for path in sorted((PACKAGE / "laws").glob("*.py")):
        offsets = [
            f"{node.value.id}[...] line {node.lineno}"
            for node in ast.walk(ast.parse(path.read_text()))
            if isinstance(node, ast.Subscript)
            and isinstance(node.value, ast.Name)
            and node.value.id in ("y", "mq", "ref", "p")
            and any(isinstance(c, ast.Constant) and isinstance(c.value, int) for c in ast.walk(node.slice))
        ]
        assert offsets == [], (path.name, offsets)
        assert not re.search(r"\b(Y_SIZE|MQ_SIZE|REF_SIZE)\b", path.read_text()), path.name


#: The layers, bottom first: a module imports only from its own layer and the ones before it.
LAYERS = (
    "mm_pin.errors",
    "mm_pin.validation",
    "mm_pin.system",
    "mm_pin.files",
    "mm_pin.model",
    "mm_pin.references",
    "mm_pin.disturbances",
    "mm_pin.sensors",
    "mm_pin.plants",
    "mm_pin.laws",
    "mm_pin.sim",
    "mm_pin.stability",
    "mm_pin.design",
    "mm_pin.experiments",
    "mm_pin.viz",
    "mm_pin.cli",
)


def _layer(module: str) -> int:
    for i, prefix in enumerate(LAYERS):
        if module == prefix or module.startswith(prefix + "."):
            return i
    assert module == "mm_pin", module  # the package's __init__: the public API, above everything
    return len(LAYERS)


def test_every_import_points_down_the_layers() -> None:
    """model <- plants <- laws <- sim <- stability, design <- experiments <- viz <- cli (docs/architecture.md)."""
    upward = [f"{a} -> {b}" for a, bs in _graph().items() for b in bs if _layer(b) > _layer(a)]
    assert sorted(upward) == []


def _python_passes(code: str) -> None:
    """Run ``code`` in a fresh interpreter (what a first import sees); it must exit 0."""
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr


def test_the_package_imports_its_names_on_first_use() -> None:
    """``import mm_pin`` leaves python-control unimported; every public name still resolves, once."""
    code = (
        "import sys, mm_pin as mp\n"
        "assert 'control' not in sys.modules, 'control imported'\n"
        "assert sorted(mp.__all__) == sorted(mp._MODULE_OF)\n"
        "assert set(mp.__all__) <= set(dir(mp))\n"
        "values = {n: getattr(mp, n) for n in mp.__all__}\n"
        "assert all(getattr(mp, n) is v for n, v in values.items())\n"
        "from mm_pin.stability import linearise\n"
        "assert mp.experiments.__name__ == 'mm_pin.experiments' and mp.viz.__name__ == 'mm_pin.viz'\n"
        "assert mp.linearise is linearise and callable(linearise)\n"
        "try:\n    mp.no_such_name\nexcept AttributeError as e:\n    assert 'no_such_name' in str(e)\n"
        "else:\n    raise SystemExit('no AttributeError')\n"
    )
    _python_passes(code)


def test_a_robot_and_its_margins_need_neither_yourdfpy_nor_trimesh() -> None:
    """Building a robot reads its URDF with ElementTree and Pinocchio: yourdfpy (and trimesh) only for payload edits."""
    code = (
        "import sys, mm_pin as mp\n"
        "from mm_pin.cli import main\n"
        "assert main(['margins', '--controllers', 'rac-afc']) == 0\n"
        "robot = mp.MobileManipulator.from_urdf()\n"
        "assert 'yourdfpy' not in sys.modules and 'trimesh' not in sys.modules, 'yourdfpy or trimesh imported'\n"
        "mp.with_payload(robot, 0.5)\n"
        "assert 'yourdfpy' in sys.modules\n"
    )
    _python_passes(code)
