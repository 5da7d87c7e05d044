"""The result of a run: every logged array, its metadata and the robot that ran, saved to and read from ``.npz``."""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mm_pin import files
from mm_pin.errors import InvalidInputError, ResultFileError, one_line
from mm_pin.model.robot import MobileManipulator
from mm_pin.validation import FloatArray

_FORMAT = "mm_pin.SimResult/1"
_ARRAYS = ("t", "q", "nu", "nu_dot", "tau", "tau_d")


def urdf_sha256(xml: str) -> str:
    """SHA-256 (hex) of a URDF text, as stored in ``SimResult.metadata["robot_sha256"]``."""
    return hashlib.sha256(xml.encode("utf-8")).hexdigest()


def _text_member(npz: Any, name: str, members: Mapping[str, tuple[tuple[int, ...], np.dtype[Any]]]) -> str:
    """A 0-d string array of a result file (its header or its URDF), checked before reading."""
    if name not in members:
        raise KeyError(f"no {name!r} entry")
    shape, dtype = members[name]
    if shape != () or dtype.kind != "U":
        raise ValueError(f"entry {name!r} has shape {shape} and dtype {dtype}, expected one text string")
    return str(npz[name])


def log_arrays(rows: int, widths: Mapping[str, int | None]) -> dict[str, FloatArray]:
    """A run's logs, ``{name: (rows, width)}`` (``width`` None: shape ``(rows,)``), as C-ordered parts of one array.

    One allocation instead of one per log. Call :func:`freeze` once the run has written them:
    :class:`SimResult` then keeps them as they are, where it copied every log again (about
    4 MB per 10 s run) to make it read-only.
    """
    sizes = {key: rows * (1 if width is None else width) for key, width in widths.items()}
    block = np.zeros(sum(sizes.values()))
    out, start = {}, 0
    for key, width in widths.items():
        part = block[start : start + sizes[key]]
        out[key] = part if width is None else part.reshape(rows, width)
        start += sizes[key]
    return out


def freeze(arrays: Mapping[str, FloatArray]) -> None:
    """Make ``arrays`` and every array they are views of read-only (the logs of :func:`log_arrays`, after a run)."""
    for array in arrays.values():
        a: Any = array
        while isinstance(a, np.ndarray):
            a.setflags(write=False)
            a = a.base


def _frozen(array: Any) -> bool:
    """True for a float64 array that no one can write: it and every array it is a view of are read-only."""
    if not (isinstance(array, np.ndarray) and array.dtype == np.float64):
        return False
    a: Any = array
    while isinstance(a, np.ndarray):
        if a.flags.writeable:
            return False
        a = a.base
    return a is None


def _readonly(array: FloatArray) -> FloatArray:
    """``array`` as a read-only float64 array: itself when no one can write it (:func:`_frozen`), else a copy."""
    if _frozen(array):
        return array
    out = np.array(array, dtype=np.float64)
    out.setflags(write=False)
    return out


@dataclass(frozen=True)
class SimResult:
    """A simulated run, sampled at every plant step.

    Attributes
    ----------
    t : ndarray, shape (N,)
        Time in [s].
    q : ndarray, shape (N, nq)
        Physical configuration (:attr:`mm_pin.model.layout.Layout.q_names`); angles are
        continuous (unwrapped) in [rad].
    nu : ndarray, shape (N, n)
        Reduced velocity in [rad/s], actuator order.
    nu_dot : ndarray, shape (N, n)
        Reduced acceleration in [rad/s^2] just after ``t`` (with ``tau[k]`` applied).
    tau : ndarray, shape (N, n)
        Actuator torque in [N m] applied from ``t`` on.
    tau_d : ndarray, shape (N, n)
        Disturbance torque in [N m] at ``t``.
    signals : dict of str to ndarray
        The controller's logged signals, each of shape (N, k), held between samples.
    metadata : dict
        JSON-serialisable facts about the run (dt, Ts, controller, status, ...).
    robot_urdf : str
        The URDF text of the robot that ran (``""`` when unknown); its SHA-256 is
        ``metadata["robot_sha256"]``. A replay rebuilds the robot from this text
        (:meth:`robot`), never from a path.
    """

    t: FloatArray
    q: FloatArray
    nu: FloatArray
    nu_dot: FloatArray
    tau: FloatArray
    tau_d: FloatArray
    signals: Mapping[str, FloatArray] = field(default_factory=dict)
    metadata: Mapping[str, Any] = field(default_factory=dict)
    robot_urdf: str = ""

    def __post_init__(self) -> None:
        n = np.shape(self.t)[0] if np.ndim(self.t) == 1 else -1
        m = np.shape(self.nu)[1] if np.ndim(self.nu) == 2 and np.shape(self.nu)[1] >= 3 else -1
        shapes = {"t": (n,), "q": (n, m + 3), "nu": (n, m), "nu_dot": (n, m), "tau": (n, m), "tau_d": (n, m)}
        for name, shape in shapes.items():
            value = getattr(self, name)
            if n < 0 or m < 0 or np.shape(value) != shape:
                expected = tuple("n" if s < 0 else s for s in shape) if m < 0 else shape
                raise InvalidInputError(
                    f"SimResult.{name} has shape {np.shape(value)}, expected {expected} "
                    "(n actuators >= 3, nq = n + 3 configuration coordinates)"
                )
            object.__setattr__(self, name, _readonly(value))
        for name in ("t", "q", "nu"):
            bad = ~np.isfinite(getattr(self, name))
            if bad.any():
                row = int(np.flatnonzero(bad.reshape(n, -1).any(axis=1))[0])
                raise InvalidInputError(f"SimResult.{name}[{row}] is not finite, expected a finite logged state")
        if n > 1 and not (np.diff(self.t) > 0).all():
            row = int(np.flatnonzero(np.diff(self.t) <= 0)[0]) + 1
            raise InvalidInputError(
                f"SimResult.t[{row}] = {self.t[row]:g} s does not follow t[{row - 1}] = {self.t[row - 1]:g} s; "
                "expected strictly increasing times"
            )
        signals = {}
        for key, value in self.signals.items():
            array = np.asarray(value, dtype=np.float64)
            if array.ndim == 1:
                array = array[:, None]
            if array.ndim != 2 or array.shape[0] != n:
                raise InvalidInputError(f"signal {key!r} has shape {array.shape}, expected ({n}, k)")
            signals[key] = _readonly(array)
        object.__setattr__(self, "signals", signals)
        try:
            metadata = json.loads(json.dumps(dict(self.metadata)))
        except (TypeError, ValueError) as exc:
            raise InvalidInputError(f"SimResult.metadata must be JSON-serialisable: {exc}") from exc
        object.__setattr__(self, "metadata", metadata)
        for key in ("dt", "Ts"):
            if key in metadata:
                value = metadata[key]
                if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 < value < 1e3:
                    raise InvalidInputError(
                        f"SimResult.metadata[{key!r}] = {value!r}, expected a period in (0, 1000) s"
                    )
        if "log_every" in metadata:
            value = metadata["log_every"]
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise InvalidInputError(f"SimResult.metadata['log_every'] = {value!r}, expected an integer >= 1")
        if not isinstance(self.robot_urdf, str):
            raise InvalidInputError(f"SimResult.robot_urdf must be a string, got {type(self.robot_urdf).__name__}")
        recorded = metadata.get("robot_sha256")
        if self.robot_urdf and recorded is not None and recorded != urdf_sha256(self.robot_urdf):
            raise InvalidInputError(
                f"SimResult.robot_urdf has SHA-256 {urdf_sha256(self.robot_urdf)[:12]}..., "
                f"but metadata records {str(recorded)[:12]}..."
            )

    def __len__(self) -> int:
        return int(self.t.shape[0])

    @property
    def diverged(self) -> bool:
        """True when the run stopped early because the state left its bounds."""
        return bool(self.metadata.get("status") == "diverged")

    def save(self, path: str | Path, *, overwrite: bool = False) -> Path:
        """Write the run to a compressed ``.npz`` file and return its path.

        Parameters
        ----------
        path : str or Path
            Destination; ``.npz`` is appended if missing.
        overwrite : bool, optional
            Replace an existing file. Without it an existing file is never touched.

        The file appears complete or not at all: it is written under a random temporary
        name in the same folder and then linked into place (:mod:`mm_pin.files`), so a
        symlink at the destination is never followed and two processes saving the same
        name cannot both succeed.

        Raises
        ------
        ResultExistsError
            The file exists (or appeared while writing) and ``overwrite`` is False.
        InvalidInputError
            The name is empty, is a folder, or its folder does not exist.
        """
        target = files.output_path(path, (".npz",))
        files.refuse_existing(target, overwrite)
        arrays = {name: getattr(self, name) for name in _ARRAYS}
        arrays.update({f"signal:{k}": v for k, v in self.signals.items()})
        header = {"format": _FORMAT, "metadata": self.metadata}
        entries: dict[str, Any] = {"__header__": np.array(json.dumps(header)), **arrays}
        if self.robot_urdf:
            entries["__robot_urdf__"] = np.array(self.robot_urdf)

        def write(handle: Any) -> None:
            np.savez_compressed(handle, **entries)

        files.write_file(target, write, overwrite=overwrite)
        return target

    @classmethod
    def load(cls, path: str | Path) -> SimResult:
        """Read a run written by :meth:`save`.

        Raises
        ------
        ResultFileError
            The file is missing, not an ``.npz`` written by mm_pin, or corrupt.
        """
        source = Path(path)
        if not source.is_file():
            raise ResultFileError(f"result file {str(source)!r} {files.not_a_file(source)}")
        try:
            members = files.npz_members(source)
            with np.load(source, allow_pickle=False) as npz:
                header = json.loads(str(_text_member(npz, "__header__", members)))
                if not isinstance(header, dict):
                    raise ResultFileError(
                        f"{str(source)!r} has a header of type {type(header).__name__}, expected a JSON object"
                    )
                if header.get("format") != _FORMAT:
                    raise ResultFileError(f"{str(source)!r} has format {header.get('format')!r}, expected {_FORMAT!r}")
                metadata = header.get("metadata", {})
                if not isinstance(metadata, dict):
                    raise ResultFileError(
                        f"{str(source)!r} has metadata of type {type(metadata).__name__}, expected a JSON object"
                    )
                for name in (*_ARRAYS, *(k for k in members if k.startswith("signal:"))):
                    if name in members and members[name][1].kind != "f":
                        raise ResultFileError(
                            f"{str(source)!r}: array {name!r} has dtype {members[name][1]}, expected float64"
                        )
                arrays = {name: npz[name] for name in _ARRAYS}
                signals = {k.split(":", 1)[1]: npz[k] for k in npz.files if k.startswith("signal:")}
                urdf = str(_text_member(npz, "__robot_urdf__", members)) if "__robot_urdf__" in members else ""
        except ResultFileError:
            raise
        except Exception as exc:  # zipfile, zlib, the .npy reader, json (RecursionError, MemoryError): the file's fault
            raise ResultFileError(
                f"{str(source)!r} is not a readable mm_pin result ({type(exc).__name__}: {one_line(exc)})"
            ) from exc
        try:
            return cls(**arrays, signals=signals, metadata=metadata, robot_urdf=urdf)
        except InvalidInputError as exc:
            raise ResultFileError(f"{str(source)!r} is inconsistent: {exc}") from exc

    def robot(self) -> MobileManipulator:
        """The robot that ran, rebuilt from the URDF text stored in the run.

        Raises
        ------
        ResultFileError
            The run stores no robot (written by mm_pin before it stored one): replay it
            with an explicit robot (``--urdf``).
        URDFError
            The stored text no longer builds a robot (a file edited by hand).
        """
        if not self.robot_urdf:
            raise ResultFileError(
                "this run stores no robot description (it was saved by an older mm_pin); "
                "pass the robot explicitly (--urdf PATH, or the robot argument)"
            )
        digest = urdf_sha256(self.robot_urdf)
        options = self.metadata.get("robot_options") or {}
        return MobileManipulator.from_urdf_string(
            self.robot_urdf,
            source=f"<robot stored in the run, sha256 {digest[:12]}>",
            wheels=options.get("wheels"),
            arm=options.get("arm"),
            end_effector=options.get("end_effector"),
            task=options.get("task"),
            casters=options.get("casters"),
            locked=options.get("locked"),
            wheel_radius=None if options.get("wheel_radius") is None else tuple(options["wheel_radius"]),
            platform_point=None if options.get("platform_point") is None else tuple(options["platform_point"]),
        )

    def columns(self) -> dict[str, FloatArray]:
        """Every logged array as named 1-D columns (``q_x``, ``nu_wheel_left``, ``Q_hat_0``, ...)."""
        out: dict[str, FloatArray] = {"t": self.t}
        m = self.nu.shape[1]
        q_names = self.metadata.get("q_names")
        actuators = self.metadata.get("actuator_names")
        if not (isinstance(q_names, list) and len(q_names) == m + 3):
            q_names = [str(i) for i in range(m + 3)]
        if not (isinstance(actuators, list) and len(actuators) == m):
            actuators = [str(i) for i in range(m)]
        for name, labels in (
            ("q", q_names),
            ("nu", actuators),
            ("nu_dot", actuators),
            ("tau", actuators),
            ("tau_d", actuators),
        ):
            array = getattr(self, name)
            for j, label in enumerate(labels):
                out[f"{name}_{label}"] = array[:, j]
        for key, array in self.signals.items():
            for j in range(array.shape[1]):
                out[f"{key}_{j}"] = array[:, j]
        return out

    def to_pandas(self) -> Any:
        """The run as a :class:`pandas.DataFrame` indexed by time in [s] (needs pandas, which mm_pin does not require).

        Raises
        ------
        ImportError
            pandas is not installed.
        """
        try:
            import pandas as pd
        except ImportError as exc:
            raise ImportError("SimResult.to_pandas() needs pandas: pip install pandas") from exc
        columns = self.columns()
        t = columns.pop("t")
        return pd.DataFrame(columns, index=pd.Index(t, name="t"))

    def summary(self) -> str:
        """A few human-readable lines about the run."""
        status = self.metadata.get("status", "?")
        if len(self) == 0:
            lines = [f"controller {self.metadata.get('controller', '?')}: no samples, status {status}"]
            if self.diverged:
                lines.append(f"  diverged before the first sample: {self.metadata.get('reason')}")
            return "\n".join(lines)
        lines = [
            f"controller {self.metadata.get('controller', '?')}: {len(self)} samples, "
            f"t = {self.t[0]:.3f} .. {self.t[-1]:.3f} s, status {status}",
            f"  final q  = {np.array2string(self.q[-1], precision=4)}",
            f"  final nu = {np.array2string(self.nu[-1], precision=4)} rad/s",
            f"  peak |tau| = {np.abs(self.tau).max(initial=0.0):.4g} N m",
        ]
        if self.diverged:
            lines.append(f"  diverged: {self.metadata.get('reason')}")
        return "\n".join(lines)
