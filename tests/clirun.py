"""Run a command of ``scripts/`` in this process, as its user would from the shell: its argv, its stdout and
stderr, its exit code. In-process because starting Python with torch and pybullet costs seconds per call;
``test_scripts.py`` checks once that the files also run as ``python scripts/NAME.py``."""

from __future__ import annotations

import importlib
import io
import os
import subprocess
from contextlib import redirect_stderr, redirect_stdout


def run_script(name: str, *args, cwd=None) -> subprocess.CompletedProcess:
    """``python scripts/NAME.py ARGS`` in-process; ``SystemExit`` becomes the return code, any other exception
    propagates (a traceback is a test failure, as it would be a bug for the user)."""
    mod = importlib.import_module("cpgbench_scripts." + name.removesuffix(".py"))
    argv = [str(a) for a in args]
    out, err = io.StringIO(), io.StringIO()
    code, here = 0, os.getcwd()
    try:
        if cwd is not None:
            os.chdir(cwd)
        with redirect_stdout(out), redirect_stderr(err):
            try:
                mod.cli(argv)
            except SystemExit as e:
                code = e.code if isinstance(e.code, int) else (0 if e.code is None else 1)
    finally:
        os.chdir(here)
    return subprocess.CompletedProcess(argv, code, out.getvalue(), err.getvalue())
