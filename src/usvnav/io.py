"""The one writer of usvnav: every file goes through a temporary file in the same folder and a rename, so a kill
at any moment leaves the old version or the new one, never half of either; a file and its sidecar are written
as one unit (both or neither); and every OSError of the file system (read-only, disk full, name too long, I/O
error, ...) becomes one :class:`WriteError` naming the file and the cause, which the CLI prints as one line with
exit status 2. JSON is written strict: a value that does not exist (NaN, an infinity) is written ``null``, never
as the ``NaN`` that ``JSON.parse`` and strict parsers reject.
"""

from __future__ import annotations

import errno
import json
import math
import os
import shutil
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

CAUSES = {
    errno.EROFS: "read-only file system",
    errno.ENOSPC: "no space left on the device",
    errno.EDQUOT: "disk quota exceeded",
    errno.ENAMETOOLONG: "file name too long",
    errno.EIO: "input/output error",
    errno.EACCES: "permission denied",
    errno.EPERM: "operation not permitted",
    errno.ENOENT: "no such file or folder",
    errno.ENOTDIR: "a part of the path is a file, not a folder",
    errno.EISDIR: "it is a folder",
    errno.EFBIG: "file too large",
    errno.EMFILE: "too many open files",
    errno.ELOOP: "too many symbolic links",
    errno.EXDEV: "crosses file systems",
}
"""The cause a user reads for an errno (the words of ``strerror``, where those are plain enough)."""


class WriteError(Exception):
    """A file that could not be written: one line, the file and the cause; nothing of it was left behind."""


def cause(exc: OSError) -> str:
    """The cause of an OSError in a few plain words (``strerror`` for an errno without words of ours)."""
    return CAUSES.get(exc.errno or -1) or exc.strerror or type(exc).__name__


def write_error(path: str | Path, exc: OSError) -> WriteError:
    """The :class:`WriteError` of writing ``path`` that failed with ``exc``."""
    return WriteError(f"cannot write {path}: {cause(exc)}")


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _prefix(path: Path) -> str:
    """The start of a temporary or probe file's name beside ``path``: its name cut to 64 bytes (a temporary name
    must fit the file system's limit however many bytes a character of the target's name takes)."""
    return "." + os.fsencode(path.name)[:64].decode(errors="ignore") + "."


def _write_temp(path: Path, data: bytes) -> str:
    """``data`` in a new temporary file beside ``path``, flushed to the disk; its name."""
    fd, tmp = tempfile.mkstemp(prefix=_prefix(path), suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; a written file gets the usual permissions
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return tmp


def _backup(path: Path, tmp: str) -> str:
    """A second name for the file now at ``path`` (a hard link; a copy where links are not possible), kept until
    every file of a unit is in place."""
    backup = tmp + ".old"
    try:
        os.link(path, backup)
    except OSError:
        shutil.copy2(path, backup)
    return backup


def atomic_write_files(files: Mapping[str | Path, bytes]) -> None:
    """Write every file of ``files`` (path -> bytes) as one unit: all temporary files first (a full disk stops
    here, before any target changed), then a backup of each target that exists, then the renames; a rename that
    fails puts back what the earlier ones replaced. Any OSError is a :class:`WriteError` naming the file it
    concerns; no temporary file is left (where even the putting back fails, the error names the backup)."""
    items = [(Path(p), data) for p, data in files.items()]
    temps: list[tuple[Path, str]] = []
    backups: dict[Path, str] = {}
    done: list[Path] = []
    current: Path = items[0][0] if items else Path(".")
    try:
        for path, data in items:
            current = path
            path.parent.mkdir(parents=True, exist_ok=True)
            temps.append((path, _write_temp(path, data)))
        for path, tmp in temps if len(temps) > 1 else []:
            current = path
            if path.is_file():
                backups[path] = _backup(path, tmp)
        for path, tmp in temps:
            current = path
            os.replace(tmp, path)
            done.append(path)
    except BaseException as exc:
        lost = _undo(done, backups)
        for _, tmp in temps:
            Path(tmp).unlink(missing_ok=True)
        if isinstance(exc, OSError):
            error = write_error(current, exc)
            if lost:
                error = WriteError(f"{error}; the old {lost[0][0]} could not be put back: it is in {lost[0][1]}")
            raise error from None
        raise
    for backup in backups.values():
        Path(backup).unlink(missing_ok=True)


def _undo(done: list[Path], backups: dict[Path, str]) -> list[tuple[Path, str]]:
    """Put back the files of a unit that were already replaced (or remove those that were new); the backups
    that could not be put back, which are kept. Every other backup is removed."""
    lost = []
    for path in reversed(done):
        try:
            if path in backups:
                os.replace(backups.pop(path), path)
            else:
                path.unlink(missing_ok=True)
        except OSError:
            lost.append((path, backups.pop(path)))
    for backup in backups.values():  # targets not reached: their old versions stand
        Path(backup).unlink(missing_ok=True)
    return lost


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same folder and a rename
    (:func:`atomic_write_files` of one file)."""
    atomic_write_files({path: data})


def strict(obj: Any) -> Any:
    """``obj`` with every float that is not finite replaced by None (JSON's ``null``: the value does not exist),
    and tuples as lists; numpy scalars become Python numbers."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: strict(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [strict(v) for v in obj]
    if isinstance(obj, np.generic | np.ndarray):  # a numpy scalar or array
        return strict(obj.tolist())
    return obj


def json_bytes(obj: Any, indent: int | None = 2) -> bytes:
    """``obj`` as strict JSON (no NaN, no Infinity: :func:`strict`) with a final newline."""
    return (json.dumps(strict(obj), indent=indent, allow_nan=False) + "\n").encode()


def atomic_write_json(path: str | Path, obj: Any, indent: int = 2) -> None:
    """``obj`` as indented strict JSON with a final newline, written atomically."""
    atomic_write_bytes(path, json_bytes(obj, indent))


def writable(path: str | Path, what: str = "output") -> Path:
    """Check, before any work starts, that ``path`` can be written: its folder exists or can be made, is a
    folder and is writable, and the name is not too long; :class:`WriteError` in one line otherwise. Nothing is
    left behind (a folder this made is removed again)."""
    path = Path(path)
    made: list[Path] = []
    parent = path.parent
    try:
        if len(os.fsencode(path.name)) > 255:  # before any stat: that fails on such a name too
            raise OSError(errno.ENAMETOOLONG, os.strerror(errno.ENAMETOOLONG))
        if path.is_dir():
            raise OSError(errno.EISDIR, os.strerror(errno.EISDIR))
        missing = [p for p in [parent, *parent.parents] if not p.exists()]
        for p in reversed(missing):
            p.mkdir()
            made.append(p)
        if not parent.is_dir():
            raise OSError(errno.ENOTDIR, os.strerror(errno.ENOTDIR))
        fd, probe = tempfile.mkstemp(prefix=_prefix(path), suffix=".probe", dir=parent)
        os.close(fd)
        os.unlink(probe)
        os.stat(parent)
    except OSError as exc:
        raise WriteError(f"cannot write {what} {path}: {cause(exc)}") from None
    finally:
        for p in reversed(made):
            try:
                p.rmdir()
            except OSError:
                pass
    return path
