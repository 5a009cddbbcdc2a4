"""Atomic writes and provenance: every long run writes temp file + rename and records where it came from."""

from __future__ import annotations

import json
import os
import platform
import shlex
import subprocess
import sys
import time
from typing import Any

import numpy as np


def atomic_write_text(path: str, text: str) -> None:
    tmp = f"{path}.tmp"
    with open(tmp, "w") as f:
        f.write(text)
    os.replace(tmp, path)


def _jsonable(o: Any):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, tuple):
        return list(o)
    raise TypeError(f"not JSON serializable: {type(o)}")


def atomic_write_json(path: str, data: Any) -> None:
    atomic_write_text(path, json.dumps(data, indent=2, default=_jsonable, allow_nan=True) + "\n")


def atomic_savez(path: str, **arrays) -> None:
    tmp = f"{path}.tmp.npz"
    np.savez(tmp, **arrays)
    os.replace(tmp, path)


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
