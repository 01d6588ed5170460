"""Atomic file writes: a crash never leaves a half-written file where a good one was."""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO

from mrd.config import ConfigError


def _umask_mode() -> int:
    """The mode a plain ``open`` would give a new file (mkstemp would give 0600)."""
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


def _fsync_dir(directory: Path) -> None:
    """Make a rename in ``directory`` durable (a no-op where directories cannot be opened)."""
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


@contextlib.contextmanager
def _replacing(path: Path) -> Iterator[str]:
    """A temporary file name beside ``path`` (same suffix, so writers that infer the format
    from it still work); on success it replaces ``path`` in one rename, on failure it is
    removed and ``path`` is left as it was."""
    if path.is_dir():
        raise IsADirectoryError(21, "is a directory, not a file name", str(path))
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=path.suffix, dir=path.parent)
    os.close(fd)
    try:
        yield tmp
        os.chmod(tmp, _umask_mode())
        os.replace(tmp, path)
        _fsync_dir(path.parent)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


@contextlib.contextmanager
def atomic_open(path: str | Path, mode: str = "w") -> Iterator[IO[str]]:
    """Open a temporary file beside ``path``; on success it replaces ``path`` in one rename."""
    with _replacing(Path(path)) as tmp, open(tmp, mode, encoding="utf-8", newline="") as f:
        yield f
        f.flush()
        os.fsync(f.fileno())


def atomic_write_text(path: str | Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically."""
    with atomic_open(path) as f:
        f.write(text)


def atomic_save(path: str | Path, save: Callable[[str], None]) -> None:
    """Call ``save(tmp_path)`` (a writer that takes a file name, such as ``savefig``) and move
    the result to ``path`` atomically."""
    with _replacing(Path(path)) as tmp:
        save(tmp)
        with open(tmp, "rb") as f:
            os.fsync(f.fileno())


def read_text(path: Path, what: str) -> str:
    """The UTF-8 text of ``path``; an unreadable or non-UTF-8 file is a :class:`ConfigError`
    naming the file and ``what`` it was meant to be."""
    try:
        return path.read_text(encoding="utf-8")
    except OSError as e:
        raise ConfigError(f"{path}: cannot read {what}: {e.strerror}") from e
    except UnicodeDecodeError as e:
        raise ConfigError(f"{path}: not UTF-8 text (byte {e.start})") from e
