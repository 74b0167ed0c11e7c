"""Small helpers shared by the modules: silencing C-level output, atomic writes, progress,
and Ctrl-C that solvers cannot swallow."""

from __future__ import annotations

import contextlib
import io
import os
import shutil
import signal
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from pathlib import Path

_INTERRUPTED = threading.Event()


def _on_sigint(signum: int, frame: object) -> None:
    _INTERRUPTED.set()
    raise KeyboardInterrupt


@contextlib.contextmanager
def sigint_flag() -> Iterator[None]:
    """While inside, Ctrl-C also sets a flag (and raises KeyboardInterrupt as usual).

    Ipopt and CasADi catch the KeyboardInterrupt of a Ctrl-C inside their loops and return
    a status instead; with the flag set, :func:`raise_if_interrupted` after the call turns it
    back into an interruption. A no-op outside the main thread and where SIGINT is ignored
    (a sweep's worker processes, which their parent stops).
    """
    if threading.current_thread() is not threading.main_thread() \
            or signal.getsignal(signal.SIGINT) in (signal.SIG_IGN, _on_sigint):
        yield
        return
    old = signal.signal(signal.SIGINT, _on_sigint)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)


def interrupted() -> bool:
    """True once Ctrl-C was pressed inside :func:`sigint_flag` (until :func:`clear_interrupt`)."""
    return _INTERRUPTED.is_set()


def raise_if_interrupted() -> None:
    """Raise KeyboardInterrupt if Ctrl-C was pressed (see :func:`sigint_flag`)."""
    if _INTERRUPTED.is_set():
        raise KeyboardInterrupt


def clear_interrupt() -> None:
    """Forget an earlier Ctrl-C (a new command starts)."""
    _INTERRUPTED.clear()


@contextlib.contextmanager
def quiet_stdout() -> Iterator[None]:
    """Silence solver banners: CasADi routes C++ output through ``sys.stdout``, plugins may
    write to file descriptor 1 directly, so both are redirected."""
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with open(os.devnull, "w") as devnull, contextlib.redirect_stdout(io.StringIO()):
            os.dup2(devnull.fileno(), 1)
            yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)


def atomic_write(path: str | Path, data: str | bytes) -> None:
    """Write a file so that readers see either the old or the complete new content."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data.encode() if isinstance(data, str) else data)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def ensure_new(final: Path, force: bool) -> None:
    """Refuse to replace an existing run folder unless ``force``."""
    from .errors import ConfigError

    if final.exists() and not force:
        raise ConfigError(str(final), "--out", "exists; pass --force to overwrite")


@contextlib.contextmanager
def staged_folder(final: str | Path, force: bool) -> Iterator[Path]:
    """Write a run folder into a hidden sibling and rename it into place when complete, so
    an interrupted run leaves nothing that looks finished and never half-replaces old
    results."""
    final = Path(final)
    ensure_new(final, force)
    final.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=final.parent, prefix=f".{final.name}.partial-"))
    try:
        yield tmp
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    if final.exists():
        shutil.rmtree(final)
    tmp.rename(final)


class Progress:
    """A one-line progress bar on stderr (silent when ``enabled`` is False or not a TTY-like
    stream is wanted)."""

    def __init__(self, total: int, label: str, enabled: bool = True, stream=None):
        self.total, self.label, self.enabled = max(total, 1), label, enabled
        self.stream = stream or sys.stderr
        self.t0 = time.perf_counter()
        self._last = -1.0

    def __call__(self, i: int) -> None:
        if not self.enabled:
            return
        now = time.perf_counter()
        if now - self._last < 0.1 and i < self.total:
            return
        self._last = now
        frac = min(i / self.total, 1.0)
        bar = "#" * int(30 * frac) + "-" * (30 - int(30 * frac))
        el = now - self.t0
        eta = el * (1 - frac) / frac if frac > 0 else 0.0
        self.stream.write(f"\r{self.label} [{bar}] {100 * frac:5.1f}%  {el:5.1f}s  eta {eta:5.1f}s")
        self.stream.flush()

    def close(self) -> None:
        if self.enabled:
            self(self.total)
            self.stream.write("\n")
            self.stream.flush()
