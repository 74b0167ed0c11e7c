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
    ``0`` (or ``false``/``no``/``off``): never compile.
ROVER_OPT_CACHE
    Folder of the compiled libraries (default ``$XDG_CACHE_HOME/rover_opt``, else
    ``~/.cache/rover_opt``).
ROVER_OPT_CC
    The C compiler (default ``$CC``, else ``cc``).
ROVER_OPT_KERNELS
    ``0``: the legacy path everywhere (the LAPACK LU terms in CasADi's virtual machine, the
    Python Newton march and one traction QP per state); the same as
    ``with use_kernels(False):``, which benchmarks and tests use to run both paths in one
    process.
"""

from __future__ import annotations

import hashlib
import logging
import os
import shutil
import subprocess
import tempfile
import threading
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
_kernels = [os.environ.get("ROVER_OPT_KERNELS", "1").strip().lower() not in _OFF]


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


def enabled() -> bool:
    """False when ``ROVER_OPT_COMPILE`` says not to compile."""
    return os.environ.get("ROVER_OPT_COMPILE", "1").strip().lower() not in _OFF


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
    log.warning("rover_opt: CasADi functions run in CasADi's virtual machine, not compiled "
                "(%s); results are the same, only slower", reason)


def _build(f: ca.Function, so: Path, cc: str, flags: tuple[str, ...]) -> None:
    """Generate ``f`` as C and compile it to ``so`` atomically (a temporary name, then a
    rename: another process never loads a half-written library)."""
    so.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="build-", dir=so.parent) as tmp:
        name = f"{so.stem}.c"
        gen = ca.CodeGenerator(name, {"with_header": False, "verbose": False})
        gen.add(f)
        gen.generate(tmp + os.sep)  # the prefix is the folder: no chdir (threads)
        out = Path(tmp) / so.name
        cmd = [cc, *flags, "-o", str(out), str(Path(tmp) / name), "-lm"]
        p = subprocess.run(cmd, capture_output=True, text=True)
        if p.returncode != 0:
            raise RuntimeError(f"{' '.join(cmd)}: {p.stderr.strip()[:500]}")
        os.replace(out, so)  # atomic within one file system


def compile_function(f: ca.Function, key: str | None = None, flags: tuple[str, ...] = CFLAGS,
                     build: bool = True) -> ca.Function:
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

    Returns
    -------
    casadi.Function
        The compiled function (same name, inputs and outputs, loaded by ``casadi.external``),
        or ``f`` (CasADi's virtual machine) when compiling is disabled, no compiler exists or
        the code cannot be generated or compiled; the first such fallback in a process logs
        one warning on the ``rover_opt`` logger.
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
    try:
        if so.exists():
            STATS["cached"] += 1
        elif not build:
            return f
        else:
            _build(f, so, cc, flags)
            STATS["compiled"] += 1
        g = ca.external(f.name(), str(so))
    except Exception as err:
        _warn_once(f"compiling {f.name()} failed: {str(err).splitlines()[0][:200]}")
        return f
    with _lock:
        _loaded[d] = g
    return g


__all__ = ["CFLAGS", "CFLAGS_LARGE", "STATS", "cache_dir", "compile_function", "compiler",
           "digest", "enabled", "kernels_on", "use_kernels"]
