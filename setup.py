"""Build of mm_pin's compiled closed loop (``csrc/*.cpp`` -> ``mm_pin._closed_loop``).

Everything else about the package is in ``pyproject.toml``. The extension is compiled
against the Pinocchio, Eigen and Boost headers that the ``pin`` and ``cmeel-eigen`` wheels
put in ``<site-packages>/cmeel.prefix/include`` (build requirements), header-only: it
links no Pinocchio library, so it does not depend on the ABI of the ``pin`` installed
at run time. Its two translation units (the loop, and the Pinocchio calls it makes) compile in
parallel, one per core (``MM_PIN_BUILD_JOBS`` sets how many at once). It is optional: where it
cannot be built (no C++ compiler), mm_pin installs without it and simulates with its Python loop
(``mm-pin info`` says which is in use).
"""

from __future__ import annotations

import sys
from pathlib import Path

from pybind11.setup_helpers import ParallelCompile, Pybind11Extension, build_ext
from setuptools import setup


def _cmeel_include() -> list[str]:
    """The include directories of the cmeel wheels in the build environment."""
    for entry in map(Path, sys.path):
        include = entry / "cmeel.prefix" / "include"
        if (include / "pinocchio").is_dir() and (include / "eigen3").is_dir():
            return [str(include), str(include / "eigen3")]
    raise RuntimeError("the Pinocchio and Eigen headers of the pin and cmeel-eigen wheels were not found on sys.path")


closed_loop = Pybind11Extension(
    "mm_pin._closed_loop",
    ["csrc/closed_loop.cpp", "csrc/pinocchio_calls.cpp"],
    include_dirs=_cmeel_include(),
    cxx_std=17,
    # Pinocchio's joint variant has 25 alternatives: its CMake target sets these limits.
    define_macros=[
        ("NDEBUG", None),
        ("BOOST_MPL_LIMIT_LIST_SIZE", "30"),
        ("BOOST_MPL_LIMIT_VECTOR_SIZE", "30"),
        ("BOOST_MPL_CFG_NO_PREPROCESSED_HEADERS", None),
        ("BOOST_FUSION_INVOKE_MAX_ARITY", "12"),
    ],
    extra_compile_args=["-O3", "-g0", "-fvisibility=hidden"],
    optional=True,
)

# Both units at once on two cores: the build's wall time is that of the longer one (.notes/native.md).
ParallelCompile("MM_PIN_BUILD_JOBS").install()
setup(ext_modules=[closed_loop], cmdclass={"build_ext": build_ext})
