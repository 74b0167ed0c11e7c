"""Compiled kernels: CasADi functions generated as C, compiled once, cached and loaded back.

:func:`compile_function` turns a :class:`casadi.Function` into a compiled one with the same
inputs, outputs and numbers (the generated C does the operations of CasADi's virtual machine
in the same order, in double precision, without ``-ffast-math``). The shared library is keyed
by a hash of the function's serialized form, the CasADi version and the compile line, so the
key follows the rover and terrain content (they are constants inside the function) with no
bookkeeping: a changed description is a new function and a new library.

Where no C compiler is found, compiling fails, or ``ROVER_OPT_COMPILE=0``, the function is
returned unchanged (CasADi's virtual machine) and one warning per process says so.

Environment
-----------
ROVER_OPT_COMPILE
    ``0`` (or ``false``/``no``/``off``): never compile (any value but those and
    ``1``/``true``/``yes``/``on`` is taken as on, with one warning; so for
    ``ROVER_OPT_KERNELS``).
ROVER_OPT_CACHE
    Folder of the compiled libraries (default ``$XDG_CACHE_HOME/rover_opt``, else
    ``~/.cache/rover_opt``).
ROVER_OPT_CC
    The C compiler (default ``$CC``, else ``cc``).
ROVER_OPT_BACKGROUND
    ``0``: a kernel asked for in the background (the model's terms, rates and Newton step,
    which depend on the ground) is not compiled at all where it is not cached: the virtual
    machine serves it. Default on: it is compiled by one background thread while the virtual
    machine serves it, and loaded once done (the next run on that ground finds it cached).
ROVER_OPT_KERNELS
    ``0``: the legacy path everywhere (the LAPACK LU terms in CasADi's virtual machine, the
    Python Newton march and one traction QP per state); the same as
    ``with use_kernels(False):``, which benchmarks and tests use to run both paths in one
    process.
"""

from __future__ import annotations

import atexit
import hashlib
import logging
import os
import shutil
import signal
import subprocess
import tempfile
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import casadi as ca

log = logging.getLogger("rover_opt")

#: The compile line; part of the cache key (a change of flags is a new library).
CFLAGS = ("-O2", "-shared", "-fPIC")

#: The compile line of large generated functions (the NLP's per-node derivatives): -O1
#: compiles CEDRA's node Hessian (17,000 operations) in 4–6 s against 5–8 s with -O2, and the
#: code runs as fast.
CFLAGS_LARGE = ("-O1", "-shared", "-fPIC")

#: What this process did: libraries compiled, loaded from the cache, and fallbacks to the VM.
STATS = {"compiled": 0, "cached": 0, "fallback": 0}

_lock = threading.Lock()
_loaded: dict[str, ca.Function] = {}   # digest -> loaded function (one dlopen per process)
_warned = False
_OFF = ("0", "false", "no", "off")
_ON = ("1", "true", "yes", "on", "")
_odd_env: set[str] = set()


def _switch(name: str) -> bool:
    """An on/off environment variable (default on); any other value is taken as on, with one
    warning naming the variable and what is allowed (a typo must not pass unnoticed)."""
    value = os.environ.get(name, "1").strip().lower()
    if value not in _OFF + _ON and name not in _odd_env:
        _odd_env.add(name)
        log.warning("%s=%r is not one of 1, true, yes, on, 0, false, no, off: taken as on",
                    name, os.environ[name][:40])
    return value not in _OFF


_kernels = [_switch("ROVER_OPT_KERNELS")]


def kernels_on() -> bool:
    """True unless the legacy path is selected (``ROVER_OPT_KERNELS=0``,
    :func:`use_kernels`)."""
    return _kernels[-1]


@contextmanager
def use_kernels(on: bool) -> Iterator[None]:
    """Select the kernel path (compiled or SX kernels, batched QPs) or the legacy path inside
    a ``with`` block (process-wide, not per thread)."""
    _kernels.append(bool(on))
    try:
        yield
    finally:
        _kernels.pop()


_background_mode = [True]


@contextmanager
def cache_only() -> Iterator[None]:
    """Inside, a function asked for in the background is loaded if cached and otherwise left
    to the virtual machine, not queued: for models of one evaluation (a step height or a
    slope tried by a bisection), whose compile would never pay."""
    _background_mode.append(False)
    try:
        yield
    finally:
        _background_mode.pop()


def enabled() -> bool:
    """False when ``ROVER_OPT_COMPILE`` says not to compile."""
    return _switch("ROVER_OPT_COMPILE")


def cache_dir() -> Path:
    """The folder of compiled libraries (``ROVER_OPT_CACHE``, else the user's cache dir)."""
    env = os.environ.get("ROVER_OPT_CACHE")
    if env:
        return Path(env).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "rover_opt"


def compiler() -> str | None:
    """Path of the C compiler (``ROVER_OPT_CC``, ``CC``, else ``cc``), or None."""
    name = os.environ.get("ROVER_OPT_CC") or os.environ.get("CC") or "cc"
    return shutil.which(name)


def digest(f: ca.Function, flags: tuple[str, ...] = CFLAGS) -> str:
    """Hash of ``f``'s serialized form, the CasADi version and the compile line."""
    h = hashlib.sha256()
    for part in (ca.__version__, " ".join(flags), f.name(), f.serialize()):
        h.update(part.encode())
        h.update(b"\0")
    return h.hexdigest()[:20]


def _warn_once(reason: str) -> None:
    global _warned
    STATS["fallback"] += 1
    with _lock:
        if _warned:
            return
        _warned = True
    log.warning("CasADi functions run in CasADi's virtual machine, not compiled (%s); results "
                "are the same, only slower", reason)


#: A ``build-*`` folder older than this (s) is a compile that died (a killed worker): removed.
STALE_BUILD = 3600.0


def _sidecar(so: Path) -> Path:
    return so.with_name(so.name + ".sha256")


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _write_synced(path: Path, data: bytes | None = None) -> None:
    """Write ``data`` (or keep the file's content) and flush it to disk before a rename."""
    with open(path, "wb" if data is not None else "rb+") as fh:
        if data is not None:
            fh.write(data)
        fh.flush()
        os.fsync(fh.fileno())


def _verified(so: Path) -> bool:
    """True when ``so`` is the library its compile wrote: its checksum file matches. A library
    cut short (a crash, a full disk) would kill the process on loading (SIGBUS), not fail."""
    try:
        return _sidecar(so).read_text().strip() == _sha256(so)
    except OSError:
        return False


def _discard(so: Path) -> None:
    for p in (so, _sidecar(so)):
        try:
            p.unlink()
        except FileNotFoundError:
            pass


def _clean_stale(folder: Path) -> None:
    now = time.time()
    for d in folder.glob("build-*"):
        try:
            if d.is_dir() and now - d.stat().st_mtime > STALE_BUILD:
                shutil.rmtree(d, ignore_errors=True)
        except OSError:
            pass


@contextmanager
def _terminate_as_exit() -> Iterator[None]:
    """Inside, SIGTERM raises SystemExit (main thread only), so that a sweep worker stopped
    while it compiles still kills its compiler and removes its build folder."""
    if threading.current_thread() is not threading.main_thread() \
            or signal.getsignal(signal.SIGTERM) != signal.SIG_DFL:
        yield
        return

    def stop(signum: int, frame: object) -> None:
        raise SystemExit(128 + signum)

    old = signal.signal(signal.SIGTERM, stop)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


def _run_compiler(cmd: list[str], tmp: str | None = None) -> subprocess.CompletedProcess:
    """Run the compiler in its own process group and kill the whole group (the driver and
    cc1, as, ld) on any exception: Ctrl-C, a worker's SIGTERM. Its temporary files go to
    ``tmp`` (the build folder), which is removed even when the compiler is killed."""
    env = None if tmp is None else {**os.environ, "TMPDIR": tmp}
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         start_new_session=True, env=env)
    _RUNNING.add(p)
    try:
        with _terminate_as_exit():
            out, err = p.communicate()
    except BaseException:
        _kill_group(p)
        p.wait()
        raise
    finally:
        _RUNNING.discard(p)
    return subprocess.CompletedProcess(cmd, p.returncode, out, err)


def _build(f: ca.Function, so: Path, cc: str, flags: tuple[str, ...]) -> None:
    """Generate ``f`` as C and compile it to ``so`` atomically: in a temporary folder, the
    library and its checksum flushed to disk, then renamed (another process never loads a
    half-written library, and a power loss cannot leave one that looks whole)."""
    so.parent.mkdir(parents=True, exist_ok=True)
    _clean_stale(so.parent)
    # A compiler killed at exit may still be writing there: what it leaves is a stale
    # build folder, removed by a later build, not a traceback.
    with tempfile.TemporaryDirectory(prefix="build-", dir=so.parent,
                                     ignore_cleanup_errors=True) as tmp:
        name = f"{so.stem}.c"
        gen = ca.CodeGenerator(name, {"with_header": False, "verbose": False})
        gen.add(f)
        gen.generate(tmp + os.sep)  # the prefix is the folder: no chdir (threads)
        out = Path(tmp) / so.name
        cmd = [cc, *flags, "-o", str(out), str(Path(tmp) / name), "-lm"]
        p = _run_compiler(cmd, tmp)
        if p.returncode != 0 or not out.is_file():
            detail = (p.stderr or p.stdout or "").strip()[:500] or f"exit {p.returncode}"
            raise RuntimeError(f"{' '.join(cmd)}: {detail}")
        _write_synced(out)
        side = Path(tmp) / _sidecar(so).name
        _write_synced(side, _sha256(out).encode())
        os.replace(out, so)  # atomic within one file system
        os.replace(side, _sidecar(so))


def compile_function(f: ca.Function, key: str | None = None, flags: tuple[str, ...] = CFLAGS,
                     build: bool = True, background: bool = False) -> ca.Function:
    """``f`` as compiled C (generated, compiled once and cached), else ``f`` itself.

    Parameters
    ----------
    f : casadi.Function
        Any function CasADi can generate as C (SX functions, MX graphs of generatable nodes:
        not ``lapacklu`` linear solves, for instance).
    key : str, optional
        A readable prefix of the library's name (default ``f.name()``); the cache key proper
        is :func:`digest`.
    flags : tuple of str
        The compiler's options (:data:`CFLAGS`, :data:`CFLAGS_LARGE`); part of the key.
    build : bool
        False: only load a library already in the cache, else return ``f`` (no warning).
    background : bool
        Where not cached, return ``f`` now and compile it in a background thread (unless
        ``ROVER_OPT_BACKGROUND=0``); :func:`upgraded` then gives the compiled function once
        it is loaded. For functions of one ground (a step height tried, a user's new course)
        whose compile would cost more than the virtual machine's whole run.

    Returns
    -------
    casadi.Function
        The compiled function (same name, inputs and outputs, loaded by ``casadi.external``),
        or ``f`` (CasADi's virtual machine) when compiling is disabled, no compiler exists or
        the code cannot be generated, compiled or loaded; the first such fallback in a process
        logs one warning on the ``rover_opt`` logger. A cached library whose checksum does not
        match (cut short), or that does not load, is compiled again once.
    """
    if not enabled():
        if build:
            _warn_once("ROVER_OPT_COMPILE=0")
        return f
    cc = compiler()
    if cc is None:
        if build:
            _warn_once("no C compiler found")
        return f
    try:
        d = digest(f, flags)
    except Exception as err:  # e.g. a function holding a Python callback cannot serialize
        _warn_once(f"{f.name()} cannot be serialized: {err}")
        return f
    with _lock:
        if d in _loaded:
            return _loaded[d]
    prefix = "".join(ch if ch.isalnum() or ch == "_" else "_" for ch in (key or f.name()))
    so = cache_dir() / f"{prefix}_{d}.so"
    step = "loading"
    try:
        g = None
        if so.exists() and _verified(so):
            try:
                g = ca.external(f.name(), str(so))
                STATS["cached"] += 1
            except Exception:  # whole but unloadable (another compiler's output): rebuild
                g = None
        if g is None:
            if not build:
                return f
            if background:
                if _background_mode[-1] and _switch("ROVER_OPT_BACKGROUND"):
                    _BACKGROUND.submit(f, so, cc, flags, d)
                return f
            _discard(so)
            step = "compiling"
            _build(f, so, cc, flags)
            STATS["compiled"] += 1
            step = "loading"
            g = ca.external(f.name(), str(so))
    except Exception as err:
        _warn_once(f"{step} {f.name()} failed: {str(err).splitlines()[0][:200]}")
        return f
    with _lock:
        _loaded[d] = g
    return g


class _Background:
    """One daemon thread compiling queued functions in turn (one compiler at a time beside
    the work); a compile still running when the process exits is killed (atexit)."""

    def __init__(self) -> None:
        self.queue: list[tuple[ca.Function, Path, str, tuple[str, ...], str]] = []
        # id(f) -> (f, digest) of a function the VM serves meanwhile (f held: ids stay unique)
        self.pending: dict[int, tuple[ca.Function, str]] = {}
        self.cond = threading.Condition()
        self.thread: threading.Thread | None = None
        self.busy = False

    def submit(self, f: ca.Function, so: Path, cc: str, flags: tuple[str, ...], d: str
               ) -> None:
        with self.cond:
            self.pending[id(f)] = (f, d)
            if any(job[4] == d for job in self.queue):
                return
            self.queue.append((f, so, cc, flags, d))
            if self.thread is None:
                self.thread = threading.Thread(target=self._run, name="rover_opt-compile",
                                               daemon=True)
                self.thread.start()
            self.cond.notify()

    def _run(self) -> None:
        while True:
            with self.cond:
                self.busy = False
                while not self.queue:
                    self.cond.wait()
                f, so, cc, flags, d = self.queue.pop(0)
                self.busy = True
            try:
                if not (so.exists() and _verified(so)):
                    _discard(so)
                    _build(f, so, cc, flags)
                    STATS["compiled"] += 1
                g = ca.external(f.name(), str(so))
            except Exception as err:  # the VM goes on serving it
                log.debug("background compile of %s failed: %s", f.name(), err)
                continue
            with _lock:
                _loaded[d] = g

    def wait(self, timeout: float = 600.0) -> bool:
        """Block until the queue is empty and nothing is compiling (tests): True if so."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            with self.cond:
                if not self.queue and not self.busy:
                    return True
            time.sleep(0.05)
        return False


_RUNNING: set[subprocess.Popen] = set()
_BACKGROUND = _Background()


def _kill_group(p: subprocess.Popen) -> None:
    """SIGKILL to the compiler's whole process group (driver, cc1, as, ld)."""
    try:
        os.killpg(p.pid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass


@atexit.register
def _kill_running_compilers() -> None:
    for p in list(_RUNNING):
        _kill_group(p)


def upgraded(f: ca.Function) -> ca.Function:
    """The compiled form of ``f`` once its background compile is loaded, else ``f``."""
    entry = _BACKGROUND.pending.get(id(f))  # f is held there: its id is not reused
    if entry is None:
        return f
    with _lock:
        return _loaded.get(entry[1], f)


def wait_for_background(timeout: float = 600.0) -> bool:
    """Wait for the background compiles (tests and benchmarks): True when all are done."""
    return _BACKGROUND.wait(timeout)


__all__ = ["CFLAGS", "CFLAGS_LARGE", "STATS", "cache_dir", "cache_only", "compile_function",
           "compiler", "digest", "enabled", "kernels_on", "upgraded", "use_kernels",
           "wait_for_background"]
