"""Checks of a URDF text before Pinocchio builds a model from it (internal).

Pinocchio reads URDF through urdfdom, which accepts physically impossible inertias
(negative mass, an inertia tensor that is not positive semi-definite or breaks the
triangle inequality) and, when a number of an ``<inertial>`` does not parse (``nan``,
``abc``, a missing ``<mass>``), logs an error on the C++ stderr and *keeps the link
without its inertial*: the model loads, lighter than described. This module

* parses the text with :mod:`xml.etree.ElementTree` and validates every link's
  ``<inertial>`` (:func:`check_inertials`);
* builds the Pinocchio model with file descriptor 2 redirected to a temporary file
  (:func:`build_model`), so that urdfdom's own lines (``Error: ... at line 607 in
  /project/urdfdom/...``) do not reach the terminal; their message goes into the
  :class:`~mm_pin.errors.URDFError` instead.

Every error names the source, the link or element, the bad value and what was expected.
"""

from __future__ import annotations

import contextlib
import math
import os
import re
import sys
import tempfile
import threading
import xml.etree.ElementTree as ET
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from mm_pin.errors import URDFError
from mm_pin.validation import FloatArray

#: Relative tolerance of the inertia checks (PSD and triangle inequality), times the
#: tensor's scale (the sum of the absolute eigenvalues, i.e. the trace when PSD), so that
#: thin rods and flat discs, which sit on the boundary, still load.
INERTIA_RTOL = 1e-9

#: A decimal floating-point literal, the form urdfdom's parser accepts (no ``nan``,
#: ``inf``, hexadecimal or ``1_0``, which Python's ``float`` would take).
_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?")
_INERTIA_KEYS = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")

# urdfdom (console_bridge) writes "Error:   <message>" then "         at line N in <file>".
_LOG_LEVEL = re.compile(r"^\s*(Error|Warning|Info|Debug):\s*(.*?)\s*$")
_LOG_WHERE = re.compile(r"^\s*at line \d+ in \S")

# File descriptor 2 is process-wide: one swap at a time (re-entrant for nested use).
_FD2_LOCK = threading.RLock()


# ---------------------------------------------------------------------- XML and inertials
def parse_xml(xml: str, source: str) -> ET.Element:
    """Parse URDF text into its root element.

    Raises
    ------
    URDFError
        The text is not well-formed XML (same message prefix as a model urdfdom refuses).
    """
    try:
        return ET.fromstring(xml)
    except ET.ParseError as exc:
        raise URDFError(f"{source}: not a valid URDF model (malformed XML: {exc})") from exc


def _number(text: str | None, where: str) -> float:
    """One finite decimal number; ``where`` names it in the message."""
    if text is None or not _NUMBER.fullmatch(text.strip()):
        raise URDFError(f"{where} = {text!r}, expected a finite decimal number")
    value = float(text)
    if not math.isfinite(value):  # overflow, e.g. "1e400"
        raise URDFError(f"{where} = {text!r} is not finite, expected a finite decimal number")
    return value


def _vector3(text: str | None, where: str) -> tuple[float, float, float]:
    """Three finite numbers separated by spaces; an absent attribute reads as zeros."""
    if text is None:
        return (0.0, 0.0, 0.0)
    parts = text.split()
    if len(parts) != 3:
        raise URDFError(f"{where} = {text!r} has {len(parts)} number(s), expected 3 finite decimal numbers")
    try:
        x, y, z = (_number(p, where) for p in parts)
    except URDFError as exc:
        raise URDFError(f"{where} = {text!r}, expected 3 finite decimal numbers") from exc
    return (x, y, z)


class InertiaShapeError(URDFError):
    """An inertia tensor that is not positive semi-definite or breaks the triangle inequality (repairable)."""

    def __init__(self, message: str, tensor: FloatArray) -> None:
        super().__init__(message)
        self.tensor = tensor


@dataclass(frozen=True)
class InertiaRepair:
    """One link's inertia replaced by the nearest physical one (:func:`nearest_physical_inertia`).

    Attributes
    ----------
    link : str
        The link's name.
    before, after : tuple of float
        Principal moments in [kg m^2], ascending, of the URDF's tensor and of its replacement.
    change : float
        Frobenius norm of the change, in [kg m^2].
    """

    link: str
    before: tuple[float, float, float]
    after: tuple[float, float, float]
    change: float

    def describe(self) -> str:
        fmt = ", ".join
        return (
            f"link {self.link!r}: principal moments [{fmt(f'{v:.6g}' for v in self.before)}] -> "
            f"[{fmt(f'{v:.6g}' for v in self.after)}] kg m^2 (change {self.change:.3g})"
        )


def nearest_physical_inertia(tensor: FloatArray) -> FloatArray:
    """The physical inertia tensor nearest to ``tensor`` (3, 3) in the Frobenius norm.

    Physical: each principal moment at most the sum of the other two (which makes them all
    >= 0). The set is invariant under rotations, so the nearest tensor keeps the principal
    axes and moves the moments lambda to the nearest point of the cone ``T lambda >= 0``,
    ``T = [[-1, 1, 1], [1, -1, 1], [1, 1, -1]]``: with ``mu = T lambda``, a non-negative
    least-squares problem in mu (:func:`scipy.optimize.nnls`).
    """
    from scipy.optimize import nnls

    symmetric = 0.5 * (tensor + tensor.T)
    moments, axes = np.linalg.eigh(symmetric)
    T_inv = 0.5 * (np.ones((3, 3)) - np.eye(3))  # lambda = T^-1 mu
    mu, _ = nnls(T_inv, moments)
    fixed = T_inv @ mu
    return np.asarray((axes * fixed) @ axes.T)


def check_inertial(element: ET.Element, where: str) -> None:
    """Validate one ``<inertial>`` element.

    Parameters
    ----------
    element : xml.etree.ElementTree.Element
        The ``<inertial>`` element.
    where : str
        Prefix of the messages, e.g. ``"robot.urdf: link 'arm_link_1'"``.

    Raises
    ------
    URDFError
        A number is missing, unparsable or not finite; the mass is negative; the
        inertia tensor is not positive semi-definite, its principal moments break the
        triangle inequality, or it is nonzero on a zero mass.
    """
    origin = element.find("origin")
    if origin is not None:
        _vector3(origin.get("xyz"), f"{where}: inertial origin xyz")
        _vector3(origin.get("rpy"), f"{where}: inertial origin rpy")

    mass_element = element.find("mass")
    if mass_element is None:
        raise URDFError(f"{where}: <inertial> has no <mass value=...>, expected one (urdfdom would drop the inertial)")
    mass = _number(mass_element.get("value"), f"{where}: mass value")
    if mass < 0.0:
        raise URDFError(f"{where}: mass = {mass!r} kg, expected >= 0")

    inertia = element.find("inertia")
    if inertia is None:
        raise URDFError(
            f"{where}: <inertial> has no <inertia ixx=... izz=...>, expected one (urdfdom would drop the inertial)"
        )
    ixx, ixy, ixz, iyy, iyz, izz = (_number(inertia.get(k), f"{where}: inertia {k}") for k in _INERTIA_KEYS)
    tensor = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    values = f"(ixx, ixy, ixz, iyy, iyz, izz) = ({ixx}, {ixy}, {ixz}, {iyy}, {iyz}, {izz}) kg m^2"
    if mass == 0.0 and np.any(tensor != 0.0):
        raise URDFError(f"{where}: mass = 0 with a nonzero inertia {values}, expected a zero inertia")
    moments = np.linalg.eigvalsh(tensor)  # ascending
    tol = INERTIA_RTOL * float(np.abs(moments).sum())
    principal = "[" + ", ".join(f"{v:.6g}" for v in moments) + "]"
    if moments[0] < -tol:
        raise InertiaShapeError(
            f"{where}: inertia {values} has principal moments {principal}, "
            "expected a positive semi-definite tensor (all moments >= 0)",
            tensor,
        )
    if moments[2] > moments[0] + moments[1] + tol:
        raise InertiaShapeError(
            f"{where}: inertia {values} has principal moments {principal}; "
            f"the largest exceeds the sum of the other two ({moments[0] + moments[1]:.6g}), "
            "expected each moment <= the sum of the other two (triangle inequality)",
            tensor,
        )


def check_inertials(root: ET.Element, source: str, *, repair: bool = False) -> list[InertiaRepair]:
    """Validate the ``<inertial>`` of every ``<link>`` of a ``<robot>`` (see :func:`check_inertial`).

    Every invalid link is listed in one error. With ``repair``, an inertia tensor that is
    not physical (not positive semi-definite, or breaking the triangle inequality) is
    replaced in ``root`` by :func:`nearest_physical_inertia` and reported in the returned
    list; other defects (a missing or unparsable number, a negative mass) are never
    repaired. A root other than ``<robot>`` is left for urdfdom to refuse.

    Raises
    ------
    URDFError
        One or more links have an invalid inertial: each with its reason.
    """
    if root.tag != "robot":
        return []
    errors: list[str] = []
    repairs: list[InertiaRepair] = []
    for link in root.findall("link"):
        name = link.get("name")
        where = f"{source}: link {name!r}"
        for inertial in link.findall("inertial"):
            try:
                check_inertial(inertial, where)
            except InertiaShapeError as exc:
                if not repair:
                    errors.append(str(exc))
                    continue
                repairs.append(_repair(inertial, str(name), exc.tensor))
            except URDFError as exc:
                errors.append(str(exc))
    if len(errors) == 1:
        raise URDFError(errors[0] + _REPAIR_HINT if "principal moments" in errors[0] and not repair else errors[0])
    if errors:
        lines = "\n".join(f"  - {e.removeprefix(source + ': ')}" for e in errors)
        hint = _REPAIR_HINT if any("principal moments" in e for e in errors) and not repair else ""
        raise URDFError(f"{source}: {len(errors)} links have an invalid inertial:\n{lines}{hint}")
    return repairs


_REPAIR_HINT = (
    "; repair_inertia=True (--repair-inertia) replaces each such tensor by the nearest physical one and reports it"
)


def _repair(inertial: ET.Element, link: str, tensor: FloatArray) -> InertiaRepair:
    """Replace the element's tensor by the nearest physical one; what changed."""
    fixed = nearest_physical_inertia(tensor)
    element = inertial.find("inertia")
    assert element is not None  # check_inertial read it
    for key, (i, j) in zip(_INERTIA_KEYS, ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)), strict=True):
        element.set(key, repr(float(fixed[i, j])))
    before = np.linalg.eigvalsh(0.5 * (tensor + tensor.T))
    after = np.linalg.eigvalsh(fixed)
    return InertiaRepair(
        link,
        (float(before[0]), float(before[1]), float(before[2])),
        (float(after[0]), float(after[1]), float(after[2])),
        float(np.linalg.norm(fixed - tensor)),
    )


# ---------------------------------------------------------------------- urdfdom's stderr
@dataclass
class CapturedText:
    """What was written to file descriptor 2 inside :func:`capture_fd2` (set on exit)."""

    text: str = ""


@contextlib.contextmanager
def capture_fd2() -> Iterator[CapturedText]:
    """Redirect file descriptor 2 (C and C++ stderr) to a temporary file.

    ``sys.stderr`` is flushed before and after, fd 2 is restored in ``finally``, and a
    module lock serialises the swap. Anything another thread writes to fd 2 meanwhile
    is captured too. When fd 2 is closed nothing is redirected and the text stays empty.
    """
    captured = CapturedText()
    with _FD2_LOCK:
        _flush_sys_stderr()
        try:
            saved = os.dup(2)
        except OSError:
            saved = -1
        if saved < 0:
            yield captured
            return
        try:
            with tempfile.TemporaryFile() as tmp:
                os.dup2(tmp.fileno(), 2)
                try:
                    yield captured
                finally:
                    _flush_sys_stderr()
                    os.dup2(saved, 2)
                    tmp.seek(0)
                    captured.text = tmp.read().decode("utf-8", errors="replace")
        finally:
            os.close(saved)


def _flush_sys_stderr() -> None:
    stream = sys.stderr
    if stream is not None:
        with contextlib.suppress(OSError, ValueError):
            stream.flush()


def urdfdom_messages(text: str) -> list[tuple[str, str]]:
    """Split urdfdom's log text into ``(level, message)`` pairs, without source locations.

    ``"Error:   Joint [j] ...\\n         at line 607 in /project/.../joint.cpp\\n"`` gives
    ``[("Error", "Joint [j] ...")]``; a message spanning lines is joined with spaces.
    """
    messages: list[tuple[str, str]] = []
    for line in text.splitlines():
        if _LOG_WHERE.match(line):
            continue
        head = _LOG_LEVEL.match(line)
        if head:
            messages.append((head.group(1), head.group(2)))
        elif line.strip():
            if messages:
                level, message = messages[-1]
                messages[-1] = (level, f"{message} {line.strip()}".strip())
            else:
                messages.append(("", line.strip()))
    return messages


def build_model(xml: str, source: str, root: pin.JointModel | None = None) -> pin.Model:
    """``pin.buildModelFromXML(xml, root)``, urdfdom's stderr captured (``root``: planar by default).

    Raises
    ------
    URDFError
        urdfdom refuses the text (the message carries urdfdom's reason), or it builds a
        model but reports an error, which means it dropped part of a link (an
        ``<inertial>``, ``<visual>`` or ``<collision>`` it could not parse).
    """
    with capture_fd2() as log:
        try:
            model = pin.buildModelFromXML(xml, pin.JointModelPlanar() if root is None else root)
        except (ValueError, RuntimeError) as exc:
            failure: Exception | None = exc
        else:
            failure = None
    messages = urdfdom_messages(log.text)
    if failure is not None:
        reason = "; ".join(m for _, m in messages) or str(failure)
        raise URDFError(f"{source}: not a valid URDF model (urdfdom: {reason})") from failure
    errors = [m for level, m in messages if level == "Error"]
    if errors:
        raise URDFError(
            f"{source}: urdfdom reported an error and dropped that part of the description "
            f"({'; '.join(errors)}); expected a URDF it parses without errors"
        )
    return model
