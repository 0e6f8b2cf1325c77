"""Output paths: made and proven writable before any long computation starts, never after."""

from __future__ import annotations

import os
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Iterator

__all__ = ["OutputPathError", "prepare_output", "atomic_file"]


class OutputPathError(ValueError):
    """An output path that cannot be written; the message names the option and the reason."""


def _probe(folder: Path, option: str, shown: str) -> None:
    """Create and delete a scratch file in `folder`: the only check that holds for every reason
    a write can fail (permissions, a read-only mount, a full quota, a folder that is a file)."""
    try:
        fd, name = tempfile.mkstemp(prefix=".amc-write-probe-", dir=folder)
        os.close(fd)
        os.unlink(name)
    except OSError as exc:
        raise OutputPathError(f"{option} = {shown!r}: cannot write into {str(folder)!r} "
                              f"({exc.strerror or exc})") from None


def prepare_output(path: str | os.PathLike[str], option: str = "--out", kind: str = "folder") -> Path:
    """Make the folders an output needs and check that it can be written; return it as a Path.

    `kind` is "folder" (the output is a folder: it is created) or "file" (its parent folders are
    created; an existing folder of that name is refused). Raises OutputPathError, whose message
    names `option`, the path and the reason.
    """
    if kind not in ("folder", "file"):
        raise ValueError(f"kind = {kind!r}: must be 'folder' or 'file'")
    p = Path(path)
    shown = str(path)
    if kind == "file" and p.is_dir():
        raise OutputPathError(f"{option} = {shown!r}: is a folder; give a file name")
    folder = p if kind == "folder" else (p.parent if str(p.parent) else Path("."))
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputPathError(f"{option} = {shown!r}: cannot create the folder {str(folder)!r} "
                              f"({exc.strerror or exc})") from None
    _probe(folder, option, shown)
    if kind == "file" and p.exists() and not os.access(p, os.W_OK):
        raise OutputPathError(f"{option} = {shown!r}: the file exists and is not writable")
    return p


@contextmanager
def atomic_file(path: str | os.PathLike[str]) -> Iterator[IO[bytes]]:
    """A binary file that exists complete or not at all: written to a temporary file beside it and
    renamed over `path` when the block ends without an error (a full disk, a signal or a crash
    mid-write leaves the previous file, or none, never a truncated one)."""
    target = Path(path)
    tmp = target.with_name(f".{target.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "wb") as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, target)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
