"""Files written whole or not at all, and output paths checked before any work.

Every file adrswarm writes (Results, scenarios, policies, checkpoints, cache entries, reports)
goes through :func:`atomic_path`: the data is written to a unique temporary name in the target's
directory and renamed over the target only once complete, so a crash, a Ctrl-C or a full disk
never leaves a half-written file under the real name, and two writers never share a temporary.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

__all__ = ["atomic_path", "write_text", "write_bytes", "check_writable", "OutputPathError"]


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


#: Mode of the files written (mkstemp makes 0600 temporaries; the result gets what open() would).
_MODE = 0o666 & ~_umask()


class OutputPathError(ValueError):
    """An output path that cannot be written (the message names the path and the reason)."""


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a unique temporary path next to ``path``; on success rename it onto ``path``.

    On any exception the temporary file is removed and ``path`` is left as it was.
    """
    target = Path(path)
    fd, name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent or ".")
    os.fchmod(fd, _MODE)
    os.close(fd)
    tmp = Path(name)
    try:
        yield tmp
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        raise


def write_text(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


def write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def check_writable(
    path: str | os.PathLike, *, overwrite: bool = True, what: str = "output", hint: str = "overwrite=True"
) -> Path:
    """Refuse, before any work, an output path that could not be written at the end.

    Checks that the parent is an existing, writable directory, that ``path`` is not a directory,
    and (unless ``overwrite``) that it does not exist yet. Raises :class:`OutputPathError`;
    ``hint`` is how the caller's user asks to replace a file (the command line: ``--overwrite``).
    Creates nothing.
    """
    target = Path(path)
    parent = target.parent if str(target.parent) else Path(".")
    if target.is_dir():
        raise OutputPathError(f"{what} path {str(target)!r} is a directory; give a file name")
    if target.exists() and not overwrite:
        raise OutputPathError(f"{what} path {str(target)!r} exists; pass {hint} to replace it")
    if not parent.exists():
        raise OutputPathError(f"{what} path {str(target)!r}: directory {str(parent)!r} does not exist")
    if not parent.is_dir():
        raise OutputPathError(f"{what} path {str(target)!r}: {str(parent)!r} is not a directory")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputPathError(f"{what} path {str(target)!r}: directory {str(parent)!r} is not writable")
    # /proc, /sys and other pseudo file systems pass access() but refuse new files: try one.
    try:
        fd, probe = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".probe", dir=parent)
    except OSError as exc:
        reason = f"cannot create files in {str(parent)!r} ({exc.strerror})"
        raise OutputPathError(f"{what} path {str(target)!r}: {reason}") from None
    os.close(fd)
    os.unlink(probe)
    return target
