"""Output paths: made and proven writable before any long computation starts, never after.

Every command writes into an output folder, files inside with fixed names. One policy for all of
them: an earlier output is never written over. A folder that exists and is not empty is left
alone, and the output goes into the first free `<folder>-2`, `<folder>-3`, ... instead, which the
command says (`fresh_output`'s note)."""

from __future__ import annotations

import os
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Iterator

__all__ = ["OutputPathError", "prepare_output", "fresh_output", "next_free", "atomic_file"]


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


def _free(p: Path) -> bool:
    """A path an output may take: nothing there, or an empty folder."""
    try:
        return not p.exists() or (p.is_dir() and not any(p.iterdir()))
    except OSError:
        return False


def next_free(path: str | os.PathLike[str]) -> Path:
    """`path` if nothing is there (or an empty folder), else the first free `path-2`, `path-3`, ..."""
    base = Path(path)
    p, i = base, 2
    while not _free(p):
        p = base.with_name(f"{base.name}-{i}")
        i += 1
    return p


def fresh_output(path: str | os.PathLike[str], option: str = "--out") -> tuple[Path, str]:
    """The output folder for `path`, created and proven writable: `path` itself if it is new or
    empty, else the first free `path-2`, `path-3`, ... (an earlier output is never written over).

    Returns (folder, note): the note is "" or the sentence that says where the output goes
    instead. A file in the way, or a folder that cannot be made or written, raises
    OutputPathError naming `option`.
    """
    base = Path(path)
    if base.exists() and not base.is_dir():
        raise OutputPathError(f"{option} = {str(path)!r}: is a file; give a folder (the outputs go inside it)")
    while True:
        p = next_free(base)
        try:
            p.mkdir(parents=True)      # the claim: a second command choosing the same name loses the race
        except FileExistsError:
            if not _free(p):
                continue
        except OSError:
            pass                       # prepare_output names the reason
        prepare_output(p, option)
        note = "" if p == base else (f"{option} {str(base)!r} holds an earlier output, left as it is; "
                                     f"writing into {str(p)!r}")
        return p, note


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
