"""File rules shared by every command: bounded reads, output paths checked against the inputs,
and atomic writes (a crash never leaves a half-written file where a good one was).

The output rules (:func:`check_outputs`), applied by every command before it does any work:

* an output is none of the command's inputs: not the same resolved path, and not the same
  ``(st_dev, st_ino)`` (which catches hard links and symlinks);
* an existing output must be a regular file: a directory, a symlink, a device, a FIFO or a
  socket is refused rather than replaced (``-`` means stdout where a command supports it);
* a file name ending in ``/`` names a directory and is refused;
* two outputs of one command are not the same file.

Every error names the path (a full disk included) and is a :class:`~mrd.config.ConfigError`
(exit 2) or an ``OSError`` carrying the file name.
"""

from __future__ import annotations

import contextlib
import math
import os
import signal
import stat
import tempfile
import threading
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import IO, Any

from mrd.errors import ConfigError

#: ``-``: stdout, for the outputs that support it.
STDOUT = "-"
#: Largest TOML config file a reader accepts, bytes.
MAX_CONFIG_BYTES = 1 << 20
#: Largest rig CSV (``mrd identify --data``), bytes: about 2 million rows.
MAX_RIG_BYTES = 128 << 20
#: Largest road CSV (``mrd simulate --road-csv``), bytes: about 6 million samples.
MAX_ROAD_BYTES = 256 << 20
#: Largest model or checkpoint zip (``model.zip``, ``checkpoint.zip``), bytes.
MAX_MODEL_BYTES = 256 << 20

PathLike = str | Path
Named = tuple[str, PathLike | None]
"""An option name (``--out``) and its path (``None``: not given)."""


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


def _resolved(path: Path) -> Path | None:
    try:
        return path.resolve()
    except (OSError, RuntimeError):
        return None


def _file_id(path: Path) -> tuple[int, int] | None:
    try:
        st = path.stat()
    except (OSError, ValueError):
        return None
    return st.st_dev, st.st_ino


def same_file(a: PathLike, b: PathLike) -> bool:
    """True when ``a`` and ``b`` name one file: the same resolved path, or the same device and
    inode (hard links, symlinks)."""
    pa, pb = Path(a), Path(b)
    ra, rb = _resolved(pa), _resolved(pb)
    if ra is not None and ra == rb:
        return True
    ia = _file_id(pa)
    return ia is not None and ia == _file_id(pb)


def _ends_with_separator(path: PathLike) -> bool:
    text = os.fspath(path)
    return text.endswith(os.sep) or (os.altsep is not None and text.endswith(os.altsep))


def check_output(name: str, path: PathLike, inputs: Iterable[Named] = (), *, allow_stdout: bool = False) -> None:
    """Refuse (``ConfigError``, exit 2) the output ``path`` of option ``name`` when it is one of
    ``inputs``, a directory (existing, or a name ending in ``/``), or an existing path that is
    not a regular file. ``-`` is stdout when ``allow_stdout``."""
    text = os.fspath(path)
    if allow_stdout and text == STDOUT:
        return
    if not text:
        raise ConfigError(f"{name}: empty file name")
    if _ends_with_separator(text):
        raise ConfigError(f"{name} {text}: ends with '/', which names a directory; give a file name")
    for in_name, in_path in inputs:
        if in_path is not None and os.fspath(in_path) != STDOUT and same_file(text, in_path):
            raise ConfigError(
                f"{name} {text}: is the same file as {in_name} {os.fspath(in_path)}; refusing to overwrite an input"
            )
    try:
        st = os.lstat(text)
    except FileNotFoundError:
        return
    except OSError as e:
        raise ConfigError(f"{name} {text}: cannot check the output path: {e.strerror}") from e
    if stat.S_ISDIR(st.st_mode):
        raise ConfigError(f"{name} {text}: is a directory, not a file name")
    if not stat.S_ISREG(st.st_mode):
        kind = "a symlink" if stat.S_ISLNK(st.st_mode) else "a device, FIFO or socket"
        raise ConfigError(
            f"{name} {text}: exists and is {kind}, not a regular file; refusing to replace it"
            + (" (use - for stdout)" if allow_stdout else "")
        )


def check_outputs(outputs: Iterable[Named], inputs: Iterable[Named] = (), *, allow_stdout: Iterable[str] = ()) -> None:
    """:func:`check_output` for every given output (``None`` paths are skipped), and no two
    outputs the same file."""
    given = [(n, p) for n, p in outputs if p is not None]
    ins = list(inputs)
    stdout_ok = set(allow_stdout)
    for k, (name, path) in enumerate(given):
        check_output(name, path, ins, allow_stdout=name in stdout_ok)
        for other, other_path in given[:k]:
            if os.fspath(path) != STDOUT and same_file(path, other_path):
                raise ConfigError(f"{name} {os.fspath(path)}: is the same file as {other} {os.fspath(other_path)}")


def check_output_dir(name: str, path: PathLike, files: Iterable[str] = (), inputs: Iterable[Named] = ()) -> None:
    """Refuse an output directory that exists as something other than a directory, and any of
    the ``files`` it will hold that breaks :func:`check_output`."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise ConfigError(f"{name} {os.fspath(path)}: exists and is not a directory")
    if not p.exists() and p.is_symlink():
        raise ConfigError(f"{name} {os.fspath(path)}: is a dangling symlink")
    ins = list(inputs)
    for f in files:
        check_output(f"{name} {os.fspath(path)}:", p / f, ins)


class Terminated(BaseException):
    """SIGTERM while a temporary output exists: raised where the process is, so the temporary
    file is removed on the way out (``mrd`` exits 143)."""


def _raise_terminated(_signum: int, _frame: object) -> None:
    raise Terminated


@contextlib.contextmanager
def _terminate_cleanly() -> Iterator[None]:
    """While a temporary output exists, SIGTERM raises :class:`Terminated` instead of killing
    the process at once. Only where SIGTERM has its default action, and only then: a long
    computation in Rust (which runs no Python signal handler) stays killable at once, and a
    handler of the caller's (``mrd train``'s) is left alone."""
    if threading.current_thread() is not threading.main_thread() or signal.getsignal(signal.SIGTERM) != signal.SIG_DFL:
        yield
        return
    signal.signal(signal.SIGTERM, _raise_terminated)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _named(e: OSError, path: Path, tmp: str | None = None) -> OSError:
    """``e`` naming ``path`` (a full disk raises ENOSPC without a file name)."""
    if e.filename is None or (tmp is not None and e.filename == tmp):
        named = OSError(e.errno, e.strerror or str(e), str(path))
        return named
    return e


@contextlib.contextmanager
def _replacing(path: PathLike) -> Iterator[str]:
    """A temporary file name beside ``path`` (same suffix, so writers that infer the format
    from it still work); on success it replaces ``path`` in one rename, on failure (an
    exception, Ctrl-C, SIGTERM) it is removed and ``path`` is left as it was."""
    check_output("output", path)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with _terminate_cleanly():
        try:
            fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=path.suffix, dir=path.parent)
        except OSError as e:
            raise _named(e, path) from e
        os.close(fd)
        try:
            yield tmp
            os.chmod(tmp, _umask_mode())
            os.replace(tmp, path)
            _fsync_dir(path.parent)
        except OSError as e:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)
            named = _named(e, path, tmp)
            if named is e:
                raise
            raise named from e
        except BaseException:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)
            raise


@contextlib.contextmanager
def atomic_open(path: PathLike, mode: str = "w") -> Iterator[IO[str]]:
    """Open a temporary file beside ``path``; on success it replaces ``path`` in one rename."""
    with _replacing(path) as tmp, open(tmp, mode, encoding="utf-8", newline="") as f:
        yield f
        f.flush()
        os.fsync(f.fileno())


def atomic_write_text(path: PathLike, text: str) -> None:
    """Write ``text`` to ``path`` atomically."""
    with atomic_open(path) as f:
        f.write(text)


def atomic_save(path: PathLike, save: Callable[[str], None]) -> None:
    """Call ``save(tmp_path)`` (a writer that takes a file name, such as ``savefig``) and move
    the result to ``path`` atomically."""
    with _replacing(path) as tmp:
        save(tmp)
        with open(tmp, "rb") as f:
            os.fsync(f.fileno())


def read_bytes(path: PathLike, what: str, max_bytes: int) -> bytes:
    """At most ``max_bytes`` of ``path``; a longer file (or an endless device such as
    ``/dev/zero``) is a :class:`ConfigError` after reading ``max_bytes + 1`` bytes."""
    try:
        with open(path, "rb") as f:
            st = os.fstat(f.fileno())
            if stat.S_ISREG(st.st_mode) and st.st_size > max_bytes:
                raise ConfigError(
                    f"{os.fspath(path)}: {what} larger than the limit of {max_bytes} bytes ({st.st_size})"
                )
            data = f.read(max_bytes + 1)
    except OSError as e:
        raise ConfigError(f"{os.fspath(path)}: cannot read {what}: {e.strerror or e}") from e
    if len(data) > max_bytes:
        raise ConfigError(f"{os.fspath(path)}: {what} larger than the limit of {max_bytes} bytes")
    return data


def check_size(path: PathLike, what: str, max_bytes: int) -> None:
    """Refuse ``path`` when it is not a regular file of at most ``max_bytes`` (for readers that
    take a file name, such as a zip reader)."""
    try:
        st = os.stat(path)
    except OSError as e:
        raise ConfigError(f"{os.fspath(path)}: cannot read {what}: {e.strerror or e}") from e
    if not stat.S_ISREG(st.st_mode):
        raise ConfigError(f"{os.fspath(path)}: {what} must be a regular file")
    if st.st_size > max_bytes:
        raise ConfigError(f"{os.fspath(path)}: {what} larger than the limit of {max_bytes} bytes ({st.st_size})")


def read_text(path: PathLike, what: str, max_bytes: int = MAX_CONFIG_BYTES) -> str:
    """The UTF-8 text of ``path`` (a leading byte-order mark is dropped), at most ``max_bytes``;
    an unreadable, oversized or non-UTF-8 file is a :class:`ConfigError` naming the file and
    ``what`` it was meant to be."""
    data = read_bytes(path, what, max_bytes)
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise ConfigError(f"{os.fspath(path)}: not UTF-8 text (byte {e.start})") from e


def csv_number(path: PathLike, lineno: int, column: str, text: str) -> float:
    """The CSV cell ``text`` (line ``lineno``, column ``column`` of ``path``) as a finite number;
    anything else is a :class:`ConfigError` naming the file, line and column."""
    try:
        value = float(text)
    except ValueError:
        raise ConfigError(f"{path}:{lineno}: column {column}: not a number: {text!r}") from None
    if not math.isfinite(value):
        raise ConfigError(f"{path}:{lineno}: column {column}: not finite: {text!r}")
    return value


def json_ready(obj: Any) -> Any:
    """``obj`` with NaN and infinities as None (JSON has neither), recursively."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: json_ready(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [json_ready(v) for v in obj]
    return obj
