"""Small helpers shared by the modules: silencing C-level output, atomic writes, progress,
and Ctrl-C that solvers cannot swallow."""

from __future__ import annotations

import contextlib
import io
import math
import os
import signal
import sys
import threading
import weakref
from collections.abc import Callable, Iterator
from typing import Any

_INTERRUPTED = threading.Event()


def _on_sigint(signum: int, frame: object) -> None:
    _INTERRUPTED.set()
    raise KeyboardInterrupt


@contextlib.contextmanager
def sigint_flag() -> Iterator[None]:
    """While inside, Ctrl-C (and SIGTERM) also sets a flag and raises KeyboardInterrupt.

    Ipopt and CasADi catch the KeyboardInterrupt of a Ctrl-C inside their loops and return
    a status instead; with the flag set, :func:`raise_if_interrupted` after the call turns it
    back into an interruption. A no-op outside the main thread and where SIGINT is ignored
    (a sweep's worker processes, which their parent stops).
    """
    if threading.current_thread() is not threading.main_thread() \
            or signal.getsignal(signal.SIGINT) in (signal.SIG_IGN, _on_sigint):
        yield
        return
    _INTERRUPTED.clear()  # the outermost guard starts afresh (a notebook's earlier Ctrl-C)
    old = signal.signal(signal.SIGINT, _on_sigint)
    # A plain `kill` is treated as Ctrl-C: the run folder is cleaned up and worker processes
    # are stopped (by default SIGTERM would leave both behind).
    term = signal.getsignal(signal.SIGTERM) == signal.SIG_DFL
    old_term = signal.signal(signal.SIGTERM, _on_sigint) if term else None
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)
        if term:
            signal.signal(signal.SIGTERM, old_term)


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
def _devnull_fd(fd: int, stream: Any) -> Iterator[None]:
    """File descriptor ``fd`` to /dev/null inside (``stream``, its Python file, flushed on
    both sides); nothing where the descriptor is closed."""
    if stream is not None:
        stream.flush()
    try:
        saved = os.dup(fd)
    except OSError:  # closed: nothing to silence
        yield
        return
    try:
        with open(os.devnull, "w") as devnull:
            os.dup2(devnull.fileno(), fd)
            yield
    finally:
        if stream is not None:
            stream.flush()
        os.dup2(saved, fd)
        os.close(saved)


@contextlib.contextmanager
def quiet_stdout() -> Iterator[None]:
    """Silence solver banners: CasADi routes C++ output through ``sys.stdout``, plugins may
    write to file descriptor 1 directly, so both are redirected (and a closed stdout is left
    closed)."""
    with _devnull_fd(1, sys.stdout), contextlib.redirect_stdout(io.StringIO()):
        yield


@contextlib.contextmanager
def quiet_stderr() -> Iterator[None]:
    """Silence file descriptor 2 (CasADi prints a failed call's inputs there, for a batch
    that is thousands of lines): for solver calls whose failure is handled, not reported."""
    with _devnull_fd(2, sys.stderr):
        yield


class Progress:
    """A progress bar on stderr (tqdm), silent when ``enabled`` is False.

    ``bar(i)`` sets the count of finished items; ``bar.note(text)`` sets the text after
    the bar; ``bar.close()`` ends it.
    """

    def __init__(self, total: int | None, label: str, enabled: bool = True, unit: str = "it"):
        self.enabled = enabled
        self._bar = None
        if enabled:  # even a disabled tqdm makes a multiprocessing lock, e.g. in every worker
            # tqdm takes ~80 ms to import: only where a bar is shown (never in a worker).
            from tqdm import tqdm

            self._bar = tqdm(total=total, desc=label, file=sys.stderr, unit=unit,
                             mininterval=0.25, leave=False, dynamic_ncols=True)

    def __call__(self, i: int) -> None:
        if self._bar is not None and i > self._bar.n:
            self._bar.update(i - self._bar.n)

    def note(self, text: str) -> None:
        if self._bar is not None:
            self._bar.set_postfix_str(text, refresh=False)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()


def json_number(v: float) -> float | str:
    """``v`` for strict JSON: the float, or "inf", "-inf" or "nan" as text."""
    v = float(v)
    if math.isfinite(v):
        return v
    return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf")


def per_model(build: Callable) -> Callable:
    """``get(model)``: ``build(model)`` once per model, kept as long as the model lives (for
    the solvers built on a model's symbolic functions, which take a fraction of a second)."""
    cache: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()

    def get(model):  # noqa: ANN001, ANN202 (any model: the builder's own argument)
        s = cache.get(model)
        if s is None:
            s = cache[model] = build(model)
        return s

    get.__doc__ = f"The (cached) {build.__name__} of a model."
    return get
