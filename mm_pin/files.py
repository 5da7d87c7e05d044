"""Writing the user's files safely (internal).

Every file mm_pin writes (a run's ``.npz``, an HTML replay, a figure, a table) goes
through :func:`write_file`:

* The bytes are written to a temporary file created exclusively (``O_CREAT | O_EXCL``,
  :func:`tempfile.mkstemp`) under a random name in the target's folder. A symlink planted
  at a predictable name is never followed, because there is no predictable name.
* Without ``overwrite`` the temporary is hard-linked to the target, which fails when
  anything, even a dangling symlink, is there: an existing file is never replaced, and of
  two processes saving the same name at once exactly one succeeds and the other is told.
  With ``overwrite`` it is renamed over the target (``os.replace``), which replaces a
  symlink itself, never the file it points to.
* The temporary is removed on every error and on ``KeyboardInterrupt`` (the CLI turns
  SIGTERM into one), so no ``*.partial`` file is left behind.

:func:`output_path` checks a destination's name before any work is done.
"""

from __future__ import annotations

import contextlib
import errno
import math
import os
import re
import tempfile
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

from mm_pin.errors import InvalidInputError, ResultExistsError, ResultFileError
from mm_pin.system import available_memory, umask

#: The suffix of temporaries (``.<name>.<random>.partial``), removed on every failure.
PARTIAL_SUFFIX = ".partial"

# errno values meaning "this file system has no hard links": fall back to a rename.
_NO_LINKS = {errno.EPERM, errno.EXDEV, errno.EMLINK, errno.ENOTSUP, errno.EOPNOTSUPP, errno.ENOSYS}


def output_path(name: str | os.PathLike[str], suffixes: tuple[str, ...], *, ignore_case: bool = False) -> Path:
    """The file a result will be written to; ``suffixes[0]`` is appended when it has none.

    Raises
    ------
    InvalidInputError
        The name is empty, names a folder (``.``, ``out/``, an existing directory) or its
        folder does not exist.
    """
    text = os.fspath(name)
    if not isinstance(text, str) or not text.strip():
        raise InvalidInputError(f"output file name is {text!r}, expected a file name such as 'run{suffixes[0]}'")
    target = Path(text)
    if text.endswith(("/", os.sep)) or target.name in ("", ".", "..") or target.is_dir():
        raise InvalidInputError(
            f"output {text!r} is a folder, expected a file name such as {str(target / ('run' + suffixes[0]))!r}"
        )
    suffix = target.suffix.lower() if ignore_case else target.suffix
    if suffix not in suffixes:
        target = target.with_name(target.name + suffixes[0])
        if target.is_dir():
            raise InvalidInputError(f"output {str(target)!r} is a folder, expected a file name")
    if not target.parent.is_dir():
        raise InvalidInputError(f"cannot write {str(target)!r}: folder {str(target.parent)!r} does not exist")
    try:
        longest = os.pathconf(target.parent, "PC_NAME_MAX")
    except (OSError, ValueError):
        longest = 255
    if len(os.fsencode(target.name)) > longest:
        raise InvalidInputError(
            f"output name {target.name[:40]!r}... is {len(os.fsencode(target.name))} bytes long; "
            f"the folder allows names of at most {longest} bytes"
        )
    return target


def file_stem(name: str) -> str:
    """``name`` as one file name component that stays in its folder.

    Every character but letters, digits and ``. _ + -`` becomes ``_`` (path separators among them),
    and a leading dot too (no hidden file, no ``..``): ``"../../escaped"`` gives ``"_._.._escaped"``.
    """
    stem = re.sub(r"[^A-Za-z0-9._+-]", "_", str(name))
    return ("_" + stem[1:] if stem.startswith(".") else stem) or "_"


def not_a_file(path: Path) -> str:
    """Why ``path``, which is not a regular file, cannot be read: for messages."""
    if path.is_dir():
        return "is a folder, expected a file"
    if path.exists():
        return "is not a regular file"
    if path.is_symlink():
        return "is a dangling symlink"
    return "does not exist"


def refuse_existing(target: Path, overwrite: bool, remedy: str = "pass overwrite=True (or --force)") -> None:
    """Raise :class:`ResultExistsError` when ``target`` exists (or is a symlink) and may not be replaced."""
    if not overwrite and os.path.lexists(target):
        raise ResultExistsError(f"{str(target)!r} exists; {remedy} to replace it")


def write_file(target: Path, write: Callable[[BinaryIO], None], *, overwrite: bool = False) -> Path:
    """Write a file through ``write(handle)`` so that it appears complete or not at all.

    Parameters
    ----------
    target : Path
        The destination.
    write : callable
        Writes the content to the binary handle it is given.
    overwrite : bool, optional
        Replace an existing ``target``; without it an existing file is never touched.

    Returns
    -------
    Path
        ``target``.

    Raises
    ------
    ResultExistsError
        ``target`` exists and ``overwrite`` is False (also when another process created
        it while this one was writing).
    InvalidInputError
        ``target`` is a folder, or its folder does not exist.
    """
    target = Path(target)
    refuse_existing(target, overwrite)
    if not target.parent.is_dir():
        raise InvalidInputError(f"cannot write {str(target)!r}: folder {str(target.parent)!r} does not exist")
    try:  # a short prefix: the temporary's name must fit wherever the target's does
        fd, tmp_name = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name[:32]}.", suffix=PARTIAL_SUFFIX)
    except OSError as exc:
        raise OSError(exc.errno, f"cannot write {str(target)!r}: {exc.strerror}") from None
    tmp = Path(tmp_name)
    try:
        with os.fdopen(fd, "wb") as handle:
            write(handle)
            handle.flush()
            os.fsync(handle.fileno())
        os.chmod(tmp, 0o666 & ~umask())
        if overwrite:
            if target.is_dir() and not target.is_symlink():
                raise InvalidInputError(f"cannot write {str(target)!r}: it is a folder")
            os.replace(tmp, target)
        else:
            _link_new(tmp, target)
    except OSError as exc:
        if isinstance(exc, ResultExistsError) or exc.filename is None:
            raise
        raise OSError(exc.errno, f"cannot write {str(target)!r}: {exc.strerror}") from None
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
    return target


def write_bytes(target: Path, data: bytes, *, overwrite: bool = False) -> Path:
    """:func:`write_file` of a byte string."""

    def write(handle: BinaryIO) -> None:
        handle.write(data)

    return write_file(target, write, overwrite=overwrite)


def _link_new(tmp: Path, target: Path) -> None:
    """Give ``tmp`` the name ``target`` only if nothing has that name (atomic where links exist)."""
    try:
        os.link(tmp, target, follow_symlinks=False)
    except FileExistsError:
        raise ResultExistsError(
            f"{str(target)!r} exists (another process may have written it just now); "
            "pass overwrite=True (or --force) to replace it"
        ) from None
    except OSError as exc:
        if exc.errno not in _NO_LINKS:
            raise
        # No hard links here (some network and FAT file systems): check, then rename.
        refuse_existing(target, False)
        os.rename(tmp, target)


def npz_members(path: Path) -> dict[str, tuple[tuple[int, ...], np.dtype[Any]]]:
    """Shape and dtype of every array of an ``.npz``, read from the ``.npy`` headers only.

    Each member's header is checked against the member's size in the archive's directory,
    and that size against what its compressed bytes can hold (NumPy writes members stored
    or deflated; deflate expands at most 1032 times) and against the memory available,
    before anything is allocated: a crafted or truncated file is refused here rather than
    ending in a ``MemoryError``.

    Raises
    ------
    ResultFileError
        A member is not a ``.npy`` array, holds Python objects, claims a shape its data
        does not fill, or more bytes than its compressed data or the machine can hold.
    """
    members: dict[str, tuple[tuple[int, ...], np.dtype[Any]]] = {}
    with zipfile.ZipFile(path) as archive:
        infos = archive.infolist()
        for info in infos:
            if info.compress_type == zipfile.ZIP_STORED:
                most = info.compress_size
            elif info.compress_type == zipfile.ZIP_DEFLATED:
                most = 1032 * info.compress_size + 1024
            else:
                raise ResultFileError(
                    f"{str(path)!r}: entry {info.filename!r} uses zip compression method {info.compress_type}, "
                    "expected stored or deflated (what NumPy writes)"
                )
            if info.file_size > most:
                raise ResultFileError(
                    f"{str(path)!r}: entry {info.filename!r} claims {info.file_size:,} bytes from "
                    f"{info.compress_size:,} compressed ones, more than its compression can give"
                )
        total = sum(info.file_size for info in infos)
        available = available_memory()
        if available is not None and total > available:
            raise ResultFileError(
                f"{str(path)!r} holds {total / 1e9:.3g} GB of arrays but "
                f"{available / 1e9:.3g} GB of memory are available"
            )
        for info in infos:
            name = info.filename[:-4] if info.filename.endswith(".npy") else info.filename
            with archive.open(info) as handle:
                try:
                    version = np.lib.format.read_magic(handle)
                    if version == (1, 0):
                        shape, _, dtype = np.lib.format.read_array_header_1_0(handle)
                    else:
                        shape, _, dtype = np.lib.format.read_array_header_2_0(handle)
                except ValueError as exc:
                    raise ResultFileError(f"{str(path)!r}: entry {name!r} is not a NumPy array ({exc})") from exc
                header_size = handle.tell()
            if dtype.hasobject:
                raise ResultFileError(f"{str(path)!r}: entry {name!r} holds Python objects, which are never loaded")
            claimed = math.prod(shape) * dtype.itemsize
            if claimed != info.file_size - header_size:
                raise ResultFileError(
                    f"{str(path)!r}: entry {name!r} claims shape {shape} of {dtype} ({claimed:,} bytes) "
                    f"but holds {info.file_size - header_size:,} bytes"
                )
            members[name] = (tuple(shape), dtype)
    return members
