"""Run folders: written whole or not at all, owned by the command and study that made them.

A run folder is written into a hidden sibling ``.NAME.partial-PID-XXXX`` and renamed into
place only when complete, so an interrupted run (Ctrl-C, a crash, SIGKILL) leaves nothing
that looks finished and never half-replaces old results; partial folders of processes that
no longer exist are removed by the next run. Every run folder carries a small marker file
naming the command and the study that made it: no command writes into a folder made by
another command or another study without ``force``, and ``force`` replaces only folders that
rover-opt made (or empty ones): never a folder of the user's own. Files and folders get the
user's umask. (A Pareto sweep's folder is the exception to staging: its store fills in place,
one finished point at a time, so that a sweep can resume.)
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import secrets
import shutil
import signal
import tempfile
import threading
import time
from collections.abc import Iterator
from dataclasses import asdict, dataclass
from pathlib import Path

from rover_opt.core.errors import RoverOptError
from rover_opt.core.util import raise_if_interrupted

MARKER = ".rover-opt-run.json"


class RunFolderExists(RoverOptError):
    """The output folder exists and is not this run's to replace (exit code 2)."""

    def __init__(self, folder: Path, owner: RunOwner | None, why: str = ""):
        self.folder = folder
        self.owner, self.why = owner, why
        made = (f"made by `rover-opt {owner.command}` for {owner.study}" if owner
                else "not made by rover-opt" if folder.is_dir() and any(folder.iterdir())
                else "not a folder" if folder.exists() and not folder.is_dir() else "empty")
        msg = f"{folder}: the run folder exists ({made}{'; ' + why if why else ''})"
        ways = "pass --force to replace it, or --out DIR to write elsewhere" if owner \
            else "use --out DIR to write elsewhere"
        super().__init__(f"{msg}; {ways}")

    def __reduce__(self):
        return (type(self), (self.folder, self.owner, self.why))


@dataclass(frozen=True)
class RunOwner:
    """Who made a run folder: the command, the study (or rover) name, and a fingerprint of
    the study's content (commands that resume, like ``pareto``, compare it)."""

    command: str
    study: str
    fingerprint: str = ""


def read_owner(folder: Path) -> RunOwner | None:
    """The owner recorded in ``folder`` (None if there is no readable marker)."""
    try:
        d = json.loads((Path(folder) / MARKER).read_text())
        return RunOwner(str(d["command"]), str(d["study"]), str(d.get("fingerprint", "")))
    except (OSError, ValueError, KeyError, TypeError):
        return None


def write_owner(folder: Path, owner: RunOwner) -> None:
    atomic_write(Path(folder) / MARKER, json.dumps({**asdict(owner), "written": time.time()}))


def check_writable(final: Path, owner: RunOwner, force: bool, resume: bool = False) -> bool:
    """Whether ``final`` may be written by ``owner``; raise :class:`RunFolderExists` if not.

    Returns True when the folder exists and is to be resumed (``resume`` and the same
    command, study and fingerprint), False when it is new, empty or to be replaced (force,
    and only if rover-opt made it).
    """
    final = Path(final)
    if not final.exists():
        return False
    if not final.is_dir():
        raise RunFolderExists(final, None, "it is a file")
    found = read_owner(final)
    if found is None and not any(final.iterdir()):
        return False
    if found is None:
        # Not ours: --force must not delete a folder of the user's own (think `--out .`).
        raise RunFolderExists(final, None, "--force replaces only run folders rover-opt made")
    if force:
        return False
    if resume and found is not None and found.command == owner.command \
            and found.study == owner.study:
        if found.fingerprint == owner.fingerprint:
            return True
        raise RunFolderExists(final, found, "for different settings or a different study, "
                              "rover or terrain content")
    raise RunFolderExists(final, found)


def umask() -> int:
    """The process's file-creation mask."""
    old = os.umask(0)
    os.umask(old)
    return old


def _chmod_tree(path: Path, mask: int) -> None:
    """Give a staged tree the modes a plain mkdir/open would (mkdtemp/mkstemp use 0700/0600)."""
    os.chmod(path, 0o777 & ~mask)
    for root, dirs, files in os.walk(path):
        for d in dirs:
            os.chmod(os.path.join(root, d), 0o777 & ~mask)
        for f in files:
            p = os.path.join(root, f)
            if not os.path.islink(p):
                os.chmod(p, 0o666 & ~mask)


def atomic_write(path: str | Path, data: str | bytes) -> None:
    """Write a file so that readers see either the old or the complete new content.

    Raises
    ------
    OSError
        Naming ``path`` (not the temporary file next to it) when it cannot be written.
    """
    path = Path(path)
    tmp = None
    try:
        if path.is_dir():
            raise IsADirectoryError(21, "Is a directory", str(path))
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
        with os.fdopen(fd, "wb") as f:
            f.write(data.encode() if isinstance(data, str) else data)
        os.chmod(tmp, 0o666 & ~umask())
        os.replace(tmp, path)
    except OSError as e:
        if tmp is not None:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
        raise OSError(e.errno, e.strerror or str(e), str(path)) from None
    except BaseException:
        if tmp is not None:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
        raise


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _pid_of(p: Path, final: Path, kind: str) -> int | None:
    try:
        return int(p.name[len(final.name) + len(kind) + 3:].split("-")[0])
    except ValueError:
        return None


def remove_stale_partials(final: Path) -> list[Path]:
    """Clean up after processes that are gone: remove their ``.NAME.partial-PID-*`` siblings of
    ``final``, and put back an old folder ``.NAME.old-PID-*`` that a run moved aside to replace
    it but died before it could (or remove it if the replacement is in place)."""
    final = Path(final)
    removed: list[Path] = []
    if not final.parent.is_dir():
        return removed
    for p in final.parent.glob(f".{final.name}.old-*"):
        pid = _pid_of(p, final, "old")
        if pid is not None and pid != os.getpid() and not _alive(pid):
            if final.exists():
                shutil.rmtree(p, ignore_errors=True)
                removed.append(p)
            else:
                os.rename(p, final)
    for p in final.parent.glob(f".{final.name}.partial-*"):
        pid = _pid_of(p, final, "partial")
        if pid is not None and pid != os.getpid() and not _alive(pid):
            shutil.rmtree(p, ignore_errors=True)
            removed.append(p)
    return removed


@contextlib.contextmanager
def _no_sigint() -> Iterator[None]:
    """Hold Ctrl-C back for the instant of a folder swap (delivered right after it)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def _commit(tmp: Path, final: Path, owner: RunOwner, force: bool) -> None:
    """Rename the complete ``tmp`` to ``final``: atomically refused if another run put a
    folder there meanwhile (without force); with force, the old folder is moved aside first
    and put back if the swap fails."""
    raise_if_interrupted()  # a Ctrl-C that a solver swallowed: do not commit
    with _no_sigint():
        if not force or not final.exists():
            try:
                os.rename(tmp, final)  # onto a non-empty folder: ENOTEMPTY, nothing lost
            except OSError as e:
                if e.errno in (errno.ENOTEMPTY, errno.EEXIST):
                    raise RunFolderExists(final, read_owner(final), "written by another run "
                                          "meanwhile") from None
                raise
            return
        # Aside under a name the next run recognizes: were this process killed right here,
        # remove_stale_partials puts it back.
        old = final.with_name(f".{final.name}.old-{os.getpid()}-{secrets.token_hex(4)}")
        os.rename(final, old)
        try:
            os.rename(tmp, final)
        except BaseException:
            os.rename(old, final)
            raise
    shutil.rmtree(old, ignore_errors=True)


@contextlib.contextmanager
def staged_folder(final: str | Path, owner: RunOwner, force: bool) -> Iterator[Path]:
    """A hidden sibling to write a run folder into, renamed to ``final`` when complete.

    Raises :class:`RunFolderExists` (before any work) if ``final`` exists and ``force`` is
    not given. An exception or Ctrl-C inside removes the partial folder and leaves any old
    ``final`` untouched.
    """
    final = Path(final)
    try:
        if final.parent.is_dir():
            remove_stale_partials(final)  # first: it may put back a folder a killed run moved
        check_writable(final, owner, force)
        final.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(dir=final.parent,
                                    prefix=f".{final.name}.partial-{os.getpid()}-"))
    except OSError as e:
        raise OSError(e.errno, f"cannot make the run folder here ({e.strerror or e})",
                      str(final)) from None
    try:
        yield tmp
        write_owner(tmp, owner)
        _chmod_tree(tmp, umask())
        if force:
            check_writable(final, owner, force)  # still ours to replace?
        _commit(tmp, final, owner, force)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


__all__ = ["MARKER", "RunFolderExists", "RunOwner", "atomic_write", "check_writable",
           "read_owner", "remove_stale_partials", "staged_folder", "write_owner"]
