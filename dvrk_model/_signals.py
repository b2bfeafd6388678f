"""Ctrl-C while the commands are still importing: one line, exit 130, from the package's first line on.

Imported first by ``dvrk_model/__init__.py`` (standard library only, a few microseconds). A
SIGINT during an import would otherwise end in a ``KeyboardInterrupt`` traceback (tens of lines,
or numpy's "importing the numpy C-extensions failed" page), or be **swallowed**: some libraries
guard their optional imports with ``except BaseException`` (trimesh, which yourdfpy imports), so
``python -m dvrk_model.check`` went on and exited 0.

:func:`install` replaces Python's default SIGINT handler by :func:`_handler`, which

- while an import is running (a frame of ``importlib._bootstrap`` on the interrupted stack):
  removes the temporary files registered by :mod:`dvrk_model._io` (:data:`TEMPORARIES`), prints
  ``"{prog}: interrupted"`` on stderr and ends the process with exit code 130 at once
  (``os._exit``: nothing can swallow it, nothing half-done is written — the outputs are written
  atomically, and a temporary file is registered here while it exists);
- otherwise raises ``KeyboardInterrupt``, exactly like Python's default handler, so
  :func:`dvrk_model._cli.run_main` reports it (``interrupted``, exit 130) after the atomic
  writers have cleaned up.

It is installed only when SIGINT has Python's default handler (an application's own handler,
or an ignored SIGINT, is left alone), in the main thread, and not in an interactive session
(``python -i``, the REPL, IPython/Jupyter), where Ctrl-C during an import must not end the
session.
"""

from __future__ import annotations

import os
import signal
import sys
import threading

__all__ = ["TEMPORARIES", "install", "installed"]

EXIT_INTERRUPTED = 130
TEMPORARIES: set[str] = set()     # temporary files that exist right now (dvrk_model._io registers them)
_IMPORT_FILES = ("<frozen importlib._bootstrap>", "<frozen importlib._bootstrap_external>")


def _prog() -> str:
    argv = list(getattr(sys, "orig_argv", ()) or ())
    if "-m" in argv[:-1]:
        return f"python -m {argv[argv.index('-m') + 1]}"
    if sys.argv and sys.argv[0] and sys.argv[0] not in ("-m", "-c"):
        return os.path.basename(sys.argv[0])
    return "dvrk_model"


def _in_import(frame) -> bool:   # noqa: ANN001 - a frame object
    depth = 0
    while frame is not None and depth < 2000:
        if frame.f_code.co_filename in _IMPORT_FILES:
            return True
        frame = frame.f_back
        depth += 1
    return False


def _handler(signum: int, frame) -> None:   # noqa: ANN001
    if not _in_import(frame):
        raise KeyboardInterrupt
    for path in list(TEMPORARIES):
        try:
            os.unlink(path)
        except OSError:
            pass
    try:
        os.write(2, f"{_prog()}: interrupted\n".encode("utf-8", "replace"))
    except OSError:
        pass
    os._exit(EXIT_INTERRUPTED)


def _interactive() -> bool:
    return bool(getattr(sys.flags, "interactive", 0)) or hasattr(sys, "ps1") or "IPython" in sys.modules


def installed() -> bool:
    """Whether SIGINT is handled by this module's handler right now."""
    return signal.getsignal(signal.SIGINT) is _handler


def install() -> bool:
    """Install the handler (see the module docstring); return whether it is installed."""
    if threading.current_thread() is not threading.main_thread() or _interactive():
        return False
    if signal.getsignal(signal.SIGINT) is not signal.default_int_handler:
        return installed()
    try:
        signal.signal(signal.SIGINT, _handler)
    except (ValueError, OSError):     # not the main interpreter
        return False
    return True


install()
