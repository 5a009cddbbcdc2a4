"""The commands in scripts/ as a user meets them: installed console commands, help for every flag with its
default, one meaning per flag name, and files that also run as ``python scripts/NAME.py``."""

import argparse
import glob
import importlib
import os
import subprocess
import sys

import pytest
from clirun import run_script
from cpgbench_scripts._cli import worker_count

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), ".."))
NAMES = sorted(os.path.basename(p)[:-3] for p in glob.glob(os.path.join(ROOT, "scripts", "*.py"))
               if not os.path.basename(p).startswith("_"))
# one shape per flag name, wherever it appears: (nargs, type, action)
SHAPES = {
    "--checkpoint": (None, None, "_StoreAction"),
    "--checkpoints": ("+", None, "_ExtendAction"),
    "--cpg": (None, None, "_StoreAction"),
    "--cpgs": ("+", None, "_ExtendAction"),
    "--seed": (None, int, "_StoreAction"),
    "--seeds": (None, int, "_StoreAction"),
    "--reset-seed": (None, int, "_StoreAction"),
    "--reset-seeds": ("+", int, "_StoreAction"),
    "--omega": (None, float, "_StoreAction"),
    "--omegas": ("*", float, "_StoreAction"),
    "--workers": (None, worker_count, "_StoreAction"),
    "--out": (None, None, "_StoreAction"),
    "--json": (None, None, "_StoreAction"),
    "--steps": (None, int, "_StoreAction"),
    "--resume": (0, None, "_StoreTrueAction"),
    "--video": (0, None, "_StoreTrueAction"),
}


def parsers():
    return {n: importlib.import_module(f"cpgbench_scripts.{n}").make_parser() for n in NAMES}


def pyproject():
    tomllib = pytest.importorskip("tomllib")
    with open(os.path.join(ROOT, "pyproject.toml"), "rb") as f:
        return tomllib.load(f)


def test_every_command_has_a_parser_a_main_and_a_console_entry_point():
    for n in NAMES:
        mod = importlib.import_module(f"cpgbench_scripts.{n}")
        assert callable(mod.make_parser) and callable(mod.main) and callable(mod.cli), n
        with open(mod.__file__) as f:
            assert f.read().rstrip().endswith('if __name__ == "__main__":\n    cli()'), n
    entries = pyproject()["project"]["scripts"]
    for command, target in entries.items():
        module, func = target.split(":")
        assert command.startswith("cpgbench-") and func == "cli", command
        assert callable(getattr(importlib.import_module(module), func)), target
    user_facing = {"optimize_cpg", "train_learned", "select_checkpoint", "evaluate", "report", "gain_sensitivity",
                   "record_video", "benchmark"}
    assert user_facing <= {t.split(":")[0].split(".")[1] for t in entries.values()}


def test_every_package_folder_is_installed():
    listed = set(pyproject()["tool"]["setuptools"]["packages"])
    found = {os.path.relpath(os.path.dirname(p), ROOT).replace(os.sep, ".")
             for top in ("cpgbench", "baselines", "learned")
             for p in glob.glob(os.path.join(ROOT, top, "**", "__init__.py"), recursive=True)}
    assert found | {"cpgbench_scripts"} == listed


def test_every_flag_has_help_and_the_help_shows_defaults():
    for n, ap in parsers().items():
        assert issubclass(ap.formatter_class, argparse.ArgumentDefaultsHelpFormatter), n
        for action in ap._actions:
            if action.dest != "help":
                assert action.help, (n, action.option_strings)


def test_one_shape_per_flag_name_in_every_command():
    seen = {}
    for n, ap in parsers().items():
        for action in ap._actions:
            for flag in action.option_strings:
                shape = (action.nargs, action.type, type(action).__name__)
                seen.setdefault(flag, {}).setdefault(shape, []).append(n)
                if flag in SHAPES:
                    assert shape == SHAPES[flag], (n, flag, shape)
    for flag, shapes in seen.items():
        assert len(shapes) == 1, (flag, shapes)


def test_a_script_file_runs_directly_and_bad_input_is_one_line_exit_2(tmp_path):
    p = subprocess.run([sys.executable, os.path.join(ROOT, "scripts", "evaluate.py"), "--controller", "cpg",
                        "--out", str(tmp_path / "x")], capture_output=True, text=True, timeout=120)
    lines = [x for x in p.stderr.splitlines() if x.strip() and not x.startswith("pybullet build time")]
    assert p.returncode == 2 and lines == ["error: --controller cpg needs --cpg FILE"], p.stderr
    q = run_script("evaluate", "--controller", "cpg", "--out", tmp_path / "x")
    assert (q.returncode, q.stderr.strip()) == (2, lines[0])
