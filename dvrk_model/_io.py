"""Safe file output and bounded file input.

Writing (:func:`atomic_open`, :func:`atomic_write_text`, :func:`atomic_write_files`): the
content goes to a temporary file in the destination's folder, is flushed to disk, and then
``os.replace``-d over the destination. What is guaranteed:

- **All or nothing.** An exception or a Ctrl-C (``KeyboardInterrupt``) at any point leaves
  the destination as it was (or absent) and no temporary file behind. SIGINT is deferred
  while the temporary file is created and registered for removal, and while a set of files
  is committed, so an interrupt cannot fall into the gap between "created" and "will be
  removed". (``kill -9`` or a power loss can leave a stray ``.NAME.XXXXXXXX.tmp``, never a
  half-written destination.)
- **Sets of files** (:func:`atomic_write_files`): every new file is written first; only then
  are the destinations replaced, in the order given, each old file kept as a backup (a hard
  link) until all are in place. If a replacement fails, the ones already done are rolled back
  from their backups. So an exception or Ctrl-C leaves either every file new or every file
  as it was. Rename alone cannot make several files change in one instant: a ``kill -9`` or a
  power loss *during the commit* (a few renames, microseconds) can leave a prefix of the set
  new, with the backups ``.NAME.XXXXXXXX.bak`` beside them.
- **Nothing else is touched.** An output that resolves to one of the command's input files
  (same file after following symlinks, or the same inode through a hard link) is refused
  (:func:`check_output_path`), so ``-o arm.toml --params arm.toml`` cannot destroy the input.
  An output that exists and is not a regular file — a FIFO, a socket, a device such as
  ``/dev/null`` or ``/dev/stdout`` — is refused rather than replaced by a regular file.
- **Symlinks are written through:** if the output is a symlink, its target is replaced (the
  link is kept and still points at it), as ``open(path, "w")`` would do; a dangling link
  creates its target.
- **Permissions:** a replaced file keeps its permission bits (``chmod`` mode); a new file gets
  0666 less the umask (not ``mkstemp``'s 0600). The owner becomes the writing user, and
  other hard links to the old file keep the old content (a new inode replaces it).
- The temporary name is short (``.`` + at most 32 characters of the name + 8 random +
  ``.tmp``), so any legal file name (255 bytes) can be written.

Reading (:func:`read_text_limited`): at most ``max_bytes`` are read (``/dev/zero`` and
endless pipes are refused at the limit, a FIFO without a writer does not block), and every
failure is a one-line ``ValueError`` naming the file.
"""

from __future__ import annotations

import errno
import os
import shutil
import signal
import stat
import tempfile
import threading
from collections.abc import Iterable, Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Any

from . import _signals
from ._limits import LIMITS, limit_value
from ._validate import quote

__all__ = [
    "atomic_open",
    "atomic_write_files",
    "atomic_write_text",
    "check_output_path",
    "check_outputs",
    "read_bytes_limited",
    "read_text_limited",
    "sigint_deferred",
]

# ---- interrupts ------------------------------------------------------------------------------
@contextmanager
def sigint_deferred() -> Iterator[None]:
    """Hold back SIGINT (Ctrl-C) for the duration of the block; deliver it when the block ends.

    Only the main thread can receive ``KeyboardInterrupt``; elsewhere (and if the handler was
    not installed from Python) this does nothing. A SIGINT received inside the block is
    delivered to the previous handler on exit (``KeyboardInterrupt`` with Python's default).
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.getsignal(signal.SIGINT)
    if old is None:
        yield
        return
    pending: list[int] = []
    try:
        signal.signal(signal.SIGINT, lambda signum, frame: pending.append(signum))
    except ValueError:          # not the main interpreter
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)
        if pending:
            if callable(old):
                old(signal.SIGINT, None)
            elif old == signal.SIG_DFL:
                signal.raise_signal(signal.SIGINT)


# ---- destinations ----------------------------------------------------------------------------
def _kind(mode: int) -> str:
    for test, name in ((stat.S_ISFIFO, "a FIFO"), (stat.S_ISCHR, "a character device"),
                       (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"), (stat.S_ISDIR, "a directory")):
        if test(mode):
            return name
    return "not a regular file"


def _same_file(a: str, b: str) -> bool:
    try:
        return os.path.samefile(a, b)
    except OSError:     # one does not exist (yet): compare the resolved names
        return os.path.realpath(a) == os.path.realpath(b)


def check_output_path(path: str | os.PathLike[str], inputs: Iterable[Any] = ()) -> Path:
    """Check that ``path`` may be written and return the file that will be written (symlinks resolved).

    Raises ``ValueError`` (one line, the path quoted) if ``path`` is a directory, exists and
    is not a regular file (FIFO, device, socket), lies in a folder that does not exist, or is
    the same file as one of ``inputs`` (``None`` entries are skipped) after following symlinks
    and hard links. Call it before the expensive work; the writers call it again.
    """
    given = os.fspath(path)
    if not given:
        raise ValueError("output path is empty; give a file name")
    target = os.path.realpath(given)
    try:
        st = os.stat(target)
    except FileNotFoundError:
        st = None
    except OSError as exc:
        raise ValueError(f"output path {quote(given)}: cannot access it ({exc.strerror or exc})") from None
    if st is not None and stat.S_ISDIR(st.st_mode):
        raise ValueError(f"output path {quote(given)} is a directory; give a file name")
    if st is not None and not stat.S_ISREG(st.st_mode):
        raise ValueError(f"output path {quote(given)} exists and is {_kind(st.st_mode)}, not a regular file; "
                         "refusing to replace it")
    folder = os.path.dirname(target) or "."
    if not os.path.isdir(folder):
        shown = os.path.dirname(given) or "."
        raise ValueError(f"output folder {quote(shown)} does not exist")
    for inp in inputs:
        if inp is None:
            continue
        if _same_file(target, os.fspath(inp)):
            raise ValueError(f"output path {quote(given)} is the input file {quote(os.fspath(inp))}; "
                             "refusing to overwrite an input: choose another output path")
    return Path(target)


# the formats matplotlib's Agg canvas writes (``fig.canvas.get_supported_filetypes()``, matplotlib 3.10),
# for the outputs written by draw.save_figure, which picks the format from the suffix
IMAGE_SUFFIXES = (".png", ".pdf", ".svg", ".svgz", ".eps", ".ps", ".jpg", ".jpeg", ".tif", ".tiff", ".webp",
                  ".avif", ".gif", ".pgf", ".raw", ".rgba")
PARAMETER_SUFFIXES = (".toml", ".json")


def _suffixes_text(suffixes: tuple[str, ...]) -> str:
    return suffixes[0] if len(suffixes) == 1 else ", ".join(suffixes[:-1]) + " or " + suffixes[-1]


def check_outputs(*outputs: tuple[str, Any, Iterable[str] | str | None], inputs: Iterable[Any] = ()) -> list[Path]:
    """Check every output of a command **before anything is written**; return their resolved paths.

    ``outputs``: ``(option, path, suffixes)`` triples, e.g. ``("--plot", args.plot, IMAGE_SUFFIXES)``;
    a ``None`` (or empty) path is an output not asked for and is skipped; ``suffixes`` is a tuple
    of accepted endings (case-insensitive, ``".png"``), one string of them separated by spaces,
    or ``None`` for any name. Raises a one-line ``ValueError`` naming the option if

    - a path cannot be written (:func:`check_output_path`: a directory, a device, a missing
      folder) or is one of ``inputs`` (``None`` entries skipped);
    - a path does not end with one of its suffixes;
    - two outputs are the same file (same name after resolving symlinks, or hard links to one
      file) — ``fit -o X --report X`` would otherwise replace one output by the other.

    >>> check_outputs(("-o", "a.toml", ".toml .json"), ("--plot", None, IMAGE_SUFFIXES))[0].name
    'a.toml'
    >>> check_outputs(("-o", "a.toml", None), ("--report", "./a.toml", None))
    Traceback (most recent call last):
    ...
    ValueError: -o and --report are the same file a.toml; give each output its own path
    >>> check_outputs(("--render", "k.txt", ".png"))
    Traceback (most recent call last):
    ...
    ValueError: --render k.txt: expected a file name ending in .png; got .txt
    """
    inputs = [i for i in inputs if i is not None]
    seen: list[tuple[str, str, Path]] = []
    for option, path, suffixes in outputs:
        if path is None or os.fspath(path) == "":
            continue
        given = os.fspath(path)
        if isinstance(suffixes, str):
            suffixes = tuple(suffixes.split())
        if suffixes is not None:
            suffixes = tuple(x.lower() for x in suffixes)
            got = Path(given).suffix
            if got.lower() not in suffixes:
                raise ValueError(f"{option} {quote(given)}: expected a file name ending in {_suffixes_text(suffixes)}; "
                                 f"got {quote(got) if got else 'no suffix'}")
        try:
            target = check_output_path(given, inputs)
        except ValueError as exc:
            raise ValueError(f"{option}: {exc}") from None
        for other_option, other, other_target in seen:
            if other_target == target or _same_file(os.fspath(other_target), os.fspath(target)):
                raise ValueError(f"{other_option} and {option} are the same file {quote(other)}; "
                                 "give each output its own path")
        seen.append((option, given, target))
    return [t for _, _, t in seen]


def _umask() -> int:
    umask = os.umask(0)
    os.umask(umask)
    return umask


def _new_mode(target: Path) -> int:
    """Permission bits for the file replacing ``target``: its own if it exists, else 0666 & ~umask."""
    try:
        return stat.S_IMODE(os.stat(target).st_mode) & 0o777
    except FileNotFoundError:
        return 0o666 & ~_umask()


def _temp_name(target: Path) -> str:
    return f".{target.name[:32]}."


def _fsync_dir(folder: Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _unlink_quietly(path: str | None) -> None:
    if path is None:
        return
    try:
        os.unlink(path)
    except FileNotFoundError:
        pass


@contextmanager
def _temporary(target: Path, mode: str) -> Iterator[tuple[IO[Any], str]]:
    """A temporary file beside ``target``, removed if the block raises (or is interrupted)."""
    tmp: str | None = None
    fh: IO[Any] | None = None
    kw = {"encoding": "utf-8", "newline": "\n"} if mode == "w" else {}
    try:
        # No KeyboardInterrupt between "created" and "known, open and registered": the descriptor is
        # owned by the file object from the moment it exists (closing it twice was the EBADF of issue 23).
        with sigint_deferred():
            fd, tmp = tempfile.mkstemp(prefix=_temp_name(target), suffix=".tmp", dir=target.parent)
            _signals.TEMPORARIES.add(tmp)
            try:
                fh = os.fdopen(fd, mode, **kw)
            except BaseException:
                os.close(fd)
                raise
        yield fh, tmp
    except BaseException:
        with sigint_deferred():
            try:
                if fh is not None:
                    fh.close()
            except OSError:          # e.g. a full disk on the final flush: the file goes anyway
                pass
            finally:
                _unlink_quietly(tmp)
        raise
    finally:
        if tmp is not None:
            _signals.TEMPORARIES.discard(tmp)


@contextmanager
def atomic_open(path: str | os.PathLike[str], mode: str = "w", *, inputs: Iterable[Any] = ()) -> Iterator[IO[Any]]:
    """Open a temporary file beside ``path`` (``mode`` ``"w"``: UTF-8 text, ``"wb"``: bytes);
    on leaving the block without an exception it replaces ``path``, otherwise it is removed.

    ``path`` is checked with :func:`check_output_path` against ``inputs`` first. See the module
    docstring for symlinks (written through) and permissions (kept).
    """
    if mode not in ("w", "wb"):
        raise ValueError(f"mode must be 'w' or 'wb'; got {mode!r}")
    target = check_output_path(path, inputs)
    with _temporary(target, mode) as (fh, tmp):
        yield fh
        fh.flush()
        os.fsync(fh.fileno())
        fh.close()
        with sigint_deferred():      # replaced and unregistered, or neither
            os.chmod(tmp, _new_mode(target))
            os.replace(tmp, target)
            _signals.TEMPORARIES.discard(tmp)
    _fsync_dir(target.parent)


def atomic_write_text(path: str | os.PathLike[str], text: str, *, inputs: Iterable[Any] = ()) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically and return the path (as given).

    ``inputs``: the files the content was made from; writing over one of them is refused.
    """
    with atomic_open(path, "w", inputs=inputs) as fh:
        fh.write(text)
    return Path(path)


def _backup(target: Path) -> str | None:
    """Keep the current ``target`` under a temporary name (a hard link, else a copy); None if absent."""
    if not target.exists():
        return None
    with sigint_deferred():
        fd, bak = tempfile.mkstemp(prefix=_temp_name(target), suffix=".bak", dir=target.parent)
        os.close(fd)
        try:
            os.unlink(bak)
            try:
                os.link(target, bak)
            except OSError as exc:
                if exc.errno not in (errno.EPERM, errno.EXDEV, errno.EMLINK, errno.ENOTSUP, errno.EOPNOTSUPP):
                    raise
                shutil.copy2(target, bak)
        except BaseException:
            _unlink_quietly(bak)
            raise
    return bak


def atomic_write_files(files: Mapping[Any, str | bytes], *, inputs: Iterable[Any] = ()) -> list[Path]:
    """Replace a set of files as a whole: afterwards either every file is new or (after an
    exception or ``KeyboardInterrupt``) every file is as it was, and no temporary or backup
    file remains. ``str`` content is written as UTF-8 text, ``bytes`` as is.

    Order: all new contents are written to temporary files first (an error here changes
    nothing); then, with SIGINT deferred, each destination in the order given gets a backup
    of its old file and is replaced; a failure rolls back the replaced ones (newest first)
    from the backups (or removes them if they did not exist before). See the module docstring
    for what ``kill -9`` during the commit can leave. Returns the paths as given.
    """
    items = list(files.items())
    inputs = list(inputs)
    targets = [check_output_path(p, inputs) for p, _ in items]
    seen: dict[Path, Any] = {}
    for (p, _), t in zip(items, targets):
        if t in seen:
            raise ValueError(f"output paths {quote(os.fspath(seen[t]))} and {quote(os.fspath(p))} are the same file")
        seen[t] = p
    temps: list[str] = []
    try:
        for (p, content), target in zip(items, targets):
            mode = "w" if isinstance(content, str) else "wb"
            with _temporary(target, mode) as (fh, tmp):
                temps.append(tmp)
                fh.write(content)
                fh.flush()
                os.fsync(fh.fileno())
                fh.close()
                os.chmod(tmp, _new_mode(target))
                _signals.TEMPORARIES.add(tmp)      # still there until the commit
        with sigint_deferred():
            _commit(targets, temps)
            _signals.TEMPORARIES.difference_update(temps)
    except BaseException:
        with sigint_deferred():
            for tmp in temps:
                _unlink_quietly(tmp)
            _signals.TEMPORARIES.difference_update(temps)
        raise
    for folder in {t.parent for t in targets}:
        _fsync_dir(folder)
    return [Path(p) for p, _ in items]


def _commit(targets: list[Path], temps: list[str]) -> None:
    """Replace each target by its temp, in order, rolling back on any failure (call with SIGINT deferred)."""
    done: list[tuple[Path, str | None]] = []   # (target, backup of its old file, or None if it is new)
    bak: str | None = None                     # backup of the target being replaced right now
    try:
        for target, tmp in zip(targets, temps):
            bak = _backup(target)
            os.replace(tmp, target)
            done.append((target, bak))
            bak = None
    except BaseException:
        _unlink_quietly(bak)                   # its target was not replaced
        for target, old in reversed(done):
            try:
                if old is None:
                    os.unlink(target)
                else:
                    os.replace(old, target)
            except OSError:                    # cannot roll this one back: its backup stays for the user
                pass
        raise
    for _, old in done:
        _unlink_quietly(old)


# ---- bounded reading ---------------------------------------------------------------------------
def _human(n: float) -> str:
    return f"{n / (1 << 20):g} MiB" if n >= (1 << 20) else f"{int(n)} bytes"


def read_bytes_limited(path: str | os.PathLike[str], max_bytes: int | str, *, what: str = "file") -> bytes:
    """The content of ``path``, at most ``max_bytes`` bytes (an int, or a key of ``_limits.LIMITS``
    such as ``"urdf_bytes"``, whose environment variable then changes it).

    Raises a one-line ``ValueError`` naming the (quoted) path if the file does not exist, cannot
    be read (a directory, no permission) or holds more than ``max_bytes`` bytes — regular files
    are refused from their size without reading; devices and pipes after ``max_bytes`` + 1
    bytes. A FIFO is opened without blocking, so a FIFO nobody writes to reads as empty.
    """
    how = ""
    if isinstance(max_bytes, str):
        how = "; " + LIMITS[max_bytes].how_to_change
        max_bytes = int(limit_value(max_bytes))
    shown = quote(os.fspath(path))
    too_big = f"{shown}: {what} is larger than the limit of {_human(max_bytes)}{how}"
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except FileNotFoundError:
        raise ValueError(f"{shown}: no such file (cannot read {what})") from None
    except OSError as exc:
        raise ValueError(f"{shown}: cannot read {what} ({exc.strerror or exc})") from None
    try:
        st = os.fstat(fd)
        if stat.S_ISDIR(st.st_mode):
            raise ValueError(f"{shown}: cannot read {what} (Is a directory)")
        if stat.S_ISREG(st.st_mode) and st.st_size > max_bytes:
            raise ValueError(too_big)
        os.set_blocking(fd, True)
        chunks, size = [], 0
        while size <= max_bytes:
            chunk = os.read(fd, min(1 << 16, max_bytes + 1 - size))
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
    except OSError as exc:
        raise ValueError(f"{shown}: cannot read {what} ({exc.strerror or exc})") from None
    finally:
        os.close(fd)
    if size > max_bytes:
        raise ValueError(too_big)
    return b"".join(chunks)


def read_text_limited(path: str | os.PathLike[str], max_bytes: int | str, *, what: str = "file") -> str:
    """:func:`read_bytes_limited` decoded as UTF-8 (a leading byte-order mark is dropped);
    text that is not UTF-8 is a one-line ``ValueError`` naming the path and the offset."""
    data = read_bytes_limited(path, max_bytes, what=what)
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ValueError(f"{quote(os.fspath(path))}: cannot read {what}: not UTF-8 text "
                         f"(byte 0x{data[exc.start]:02x} at offset {exc.start})") from None
