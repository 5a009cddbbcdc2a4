"""Run a command of ``scripts/`` in this process, as its user would from the shell: its argv, its stdout and
stderr, its exit code. In-process because starting Python with torch and pybullet costs seconds per call;
``test_scripts.py`` checks once that the files also run as ``python scripts/NAME.py``."""

from __future__ import annotations

import importlib
import io
import os
import subprocess
from contextlib import redirect_stderr, redirect_stdout

from learned.trainer import TIMING_COLUMNS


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


def train_split_and_resumed(tmp_path, args: list, steps: int) -> tuple[dict, list[dict]]:
    """``train_learned.py ARGS`` for ``steps`` in one go and in two halves (the second with ``--resume``): asserts
    both end with the same weights and the same progress.csv but for its timing columns; returns the run's
    checkpoint and its progress rows."""
    import csv

    import torch

    full, half = tmp_path / "full", tmp_path / "half"
    for extra in (["--timesteps", steps, "--out", full], ["--timesteps", steps // 2, "--out", half],
                  ["--timesteps", steps, "--out", half, "--resume"]):
        p = run_script("train_learned", *args, *extra)
        assert p.returncode == 0, p.stderr[-2000:]
    a = torch.load(full / "checkpoint.pt", weights_only=True)
    b = torch.load(half / "checkpoint.pt", weights_only=True)
    for k in a["model"]:
        torch.testing.assert_close(a["model"][k], b["model"][k], rtol=0, atol=0)
    ra, rb = (list(csv.DictReader(open(d / "progress.csv"))) for d in (full, half))
    assert [{k: v for k, v in r.items() if k not in TIMING_COLUMNS} for r in ra] == \
        [{k: v for k, v in r.items() if k not in TIMING_COLUMNS} for r in rb]
    return a, ra
