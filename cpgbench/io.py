"""Atomic writes, run locks and provenance: every file is written under a unique temporary name beside it,
flushed to disk and renamed onto its path; a run's folder is held by one process at a time; every result records
where it came from."""

from __future__ import annotations

import contextlib
import errno
import json
import os
import platform
import shlex
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from typing import Any

import numpy as np

from cpgbench.errors import CpgbenchError


def _fsync_dir(folder: str) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:  # not every platform opens folders
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_path(path: str) -> Iterator[str]:
    """A unique temporary path beside ``path`` (same folder, same extension) to write to; when the block ends
    without an error it is flushed to disk and renamed onto ``path`` (readers see the old file or the new one,
    never a part; two writers never share a temporary file); on an error it is removed."""
    folder = os.path.dirname(os.path.abspath(path))
    base, ext = os.path.splitext(os.path.basename(path))
    fd, tmp = tempfile.mkstemp(prefix=f".{base}.", suffix=f".tmp{ext}", dir=folder)
    os.close(fd)
    try:
        yield tmp
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp's file is private; the result gets the usual permissions
        os.replace(tmp, path)
        _fsync_dir(folder)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)


def atomic_write_text(path: str, text: str) -> None:
    with atomic_path(path) as tmp, open(tmp, "w") as f:
        f.write(text)


def _jsonable(o: Any):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, tuple):
        return list(o)
    raise TypeError(f"not JSON serializable: {type(o)}")


def read_json(path: str, not_found: str, malformed: str) -> Any:
    """``path``'s JSON, or a one-line error: ``not_found`` (with ``{path}``) when it is missing, ``malformed``
    (with ``{path}`` and ``{exc}``) when it is not JSON, is a folder or cannot be read.  JSON's bare ``NaN`` and
    ``Infinity`` are read as numbers: :mod:`cpgbench.schema` rejects them where a finite number belongs."""
    try:
        with open(path) as f:
            return json.load(f)
    except FileNotFoundError:
        raise CpgbenchError(not_found.format(path=path)) from None
    except IsADirectoryError:
        raise CpgbenchError(malformed.format(path=path, exc="it is a folder")) from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise CpgbenchError(malformed.format(path=path, exc=exc)) from None
    except OSError as exc:  # permissions, a file that cannot be read
        raise CpgbenchError(malformed.format(path=path, exc=f"cannot be read: {exc.strerror or exc}")) from None


def atomic_write_json(path: str, data: Any) -> None:
    atomic_write_text(path, json.dumps(data, indent=2, default=_jsonable, allow_nan=True) + "\n")


def atomic_copy(src: str, dst: str) -> None:
    """A copy of ``src`` at ``dst``, written like every other file (:func:`atomic_path`)."""
    with atomic_path(dst) as tmp:
        shutil.copyfile(src, tmp)


def atomic_savez(path: str, **arrays) -> None:
    with atomic_path(path) as tmp:
        np.savez(tmp, **arrays)


LOCK_NAME = ".lock"


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # alive, another user's
        return True
    return True


@contextlib.contextmanager
def run_lock(folder: str) -> Iterator[None]:
    """Hold ``folder`` (a run's output folder, created if needed) for this process: ``folder/.lock`` holds the
    owner's pid, created exclusively; a second run on the same folder is a one-line error naming the owner while
    the owner lives; a lock left by a process that died is taken over. Removed when the block ends."""
    os.makedirs(folder, exist_ok=True)
    lock = os.path.join(folder, LOCK_NAME)
    for _ in range(2):
        try:
            fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            try:
                with open(lock) as f:
                    owner = int(f.read().strip() or 0)
            except (OSError, ValueError):
                owner = 0
            if owner and owner != os.getpid() and _pid_alive(owner):
                raise CpgbenchError(f"{folder} is in use by another run (pid {owner}); wait for it or choose "
                                    "another --out") from None
            with contextlib.suppress(FileNotFoundError):
                os.remove(lock)  # its owner died: take it over
            continue
        with os.fdopen(fd, "w") as f:
            f.write(f"{os.getpid()}\n")
        break
    else:
        raise CpgbenchError(f"{folder}: could not take its lock {lock}")
    try:
        yield
    finally:
        with contextlib.suppress(OSError):
            os.remove(lock)


MIN_FREE_MB = 64  # what a run folder needs at least: checkpoints (a few MB each, kept copies), logs, plots


def check_writable_folder(folder: str, flag: str = "--out", min_free_mb: float = MIN_FREE_MB) -> None:
    """A one-line error, before any compute, when ``folder`` cannot hold a run: a file stands there, it (or
    the nearest existing folder above it) cannot be written to, or its disk has less than ``min_free_mb`` free."""
    path = os.path.abspath(folder)
    if os.path.exists(path) and not os.path.isdir(path):
        raise CpgbenchError(f"{flag} {folder} is a file, not a folder")
    probe = path
    while not os.path.exists(probe):
        parent = os.path.dirname(probe)
        if parent == probe:
            break
        probe = parent
    if not os.path.isdir(probe):
        raise CpgbenchError(f"{flag} {folder}: {probe} is a file, not a folder")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise CpgbenchError(f"{flag} {folder}: {probe} is not writable")
    try:
        st = os.statvfs(probe)
    except (OSError, AttributeError):  # no statvfs here: the write itself will say
        return
    free_mb = st.f_bavail * st.f_frsize / 2**20
    if free_mb < min_free_mb:
        raise CpgbenchError(f"{flag} {folder}: only {free_mb:.0f} MB free on its disk; a run needs at least "
                            f"{min_free_mb:.0f} MB")


def describe_os_error(exc: OSError, what: str) -> str:
    """One line for an I/O failure while writing ``what`` (disk full, permissions, ...)."""
    reason = {errno.ENOSPC: "the disk is full", errno.EACCES: "permission denied", errno.EROFS: "read-only file "
              "system", errno.EDQUOT: "disk quota exceeded"}.get(exc.errno, exc.strerror or type(exc).__name__)
    return f"could not write {what}: {reason}"


def git_commit() -> str:
    """The repo's HEAD commit (with ``+dirty`` when the tree has uncommitted changes), or 'unknown'."""
    here = os.path.dirname(os.path.abspath(__file__))
    try:
        sha = subprocess.run(["git", "rev-parse", "HEAD"], cwd=here, capture_output=True, text=True,
                             timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=here,
                               capture_output=True, text=True, timeout=10).stdout.strip()
        return (sha + ("+dirty" if dirty else "")) or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))  # the repository (cpgbench/..)


def repo_relative(path: str) -> str:
    """``path`` relative to the repository root when it lies inside it (so that a stored path names the file
    on any checkout), else as given."""
    p = os.path.abspath(path)
    return os.path.relpath(p, ROOT) if p.startswith(ROOT + os.sep) else path


_COMMAND: list[str] | None = None  # the running command's argv, set by the scripts' runner (set_command)


def set_command(argv: list[str] | None) -> list[str] | None:
    """Record ``argv`` (script first) as the command that stored files name, in place of ``sys.argv`` (a command
    run in-process, or through its console entry point); returns the previous value, ``None`` to restore."""
    global _COMMAND
    prev, _COMMAND = _COMMAND, None if argv is None else [str(a) for a in argv]
    return prev


def _argv() -> list[str]:
    """The running command (``set_command``) or ``sys.argv``, with a script file given by a path inside the
    repository written relative to it."""
    argv = _COMMAND if _COMMAND is not None else sys.argv
    if argv and os.path.isfile(argv[0]):
        return [repo_relative(argv[0]), *argv[1:]]
    return list(argv)


def argv_line() -> str:
    """This process's arguments as a shell command line (each quoted where needed), so that a command written
    beside a result reruns verbatim from the repository root: e.g. ``--group 'walks, one gait' passes``; a
    script given by an absolute path inside the repository is written relative to it."""
    return shlex.join(_argv())


def provenance(**extra) -> dict:
    """Command line, git commit, host facts and the time; ``extra`` (seed, steps, wall time...) added."""
    return {
        "command": " ".join(shlex.quote(a) for a in [os.path.basename(sys.executable)] + _argv()),
        "git_commit": git_commit(),
        "python": platform.python_version(),
        "machine": f"{platform.machine()} {os.cpu_count()} cpus",
        "date": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        **extra,
    }
