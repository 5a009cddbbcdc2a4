"""scripts/optimize_cpg.py as its user meets it: it never overwrites a run, checks every argument before it
writes a byte, names its run, reports what it wrote and what to run next, and records the executor that ran."""

import argparse
import json
import os
import shlex
import sys
from dataclasses import asdict

import pytest
from clirun import run_script

from baselines.optimize import OptimizeConfig
from cpgbench.errors import CpgbenchError

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), ".."))
SCRIPT = os.path.join(ROOT, "scripts", "optimize_cpg.py")
TINY = ["--generations", "1", "--popsize", "4", "--omegas", "10", "--reset-seeds", "0", "--steps", "50",
        "--workers", "0"]
REFUSAL = "holds a run already: continue it with --resume, or choose another --out"


def cli(*args, cwd=None):
    return run_script("optimize_cpg", *args, cwd=cwd)


def error_line(p) -> str:
    """The one line a rejected run prints (pybullet's build banner aside)."""
    lines = [x for x in p.stderr.splitlines() if x.strip() and not x.startswith("pybullet build time")]
    assert p.returncode == 2 and len(lines) == 1 and lines[0].startswith("error: "), p.stderr[-2000:]
    return lines[0]


def snapshot(folder) -> dict:
    out = {}
    for dirpath, _, files in os.walk(folder):
        for f in files:
            path = os.path.join(dirpath, f)
            st = os.stat(path)
            out[os.path.relpath(path, folder)] = (open(path, "rb").read(), st.st_mtime_ns)
    return out


def fake_run(folder, **cfg):
    """A folder as a run leaves it after its first generation (config.json matches ``cfg``)."""
    os.makedirs(folder)
    with open(os.path.join(folder, "config.json"), "w") as f:
        json.dump({"optimize": asdict(OptimizeConfig(**cfg)), "workers": 0, "executor": "serial"}, f)
    with open(os.path.join(folder, "history.csv"), "w") as f:
        f.write("generation,evaluations,best_fitness,gen_best,gen_mean,sigma,wall_s\n1,4,1.0,1.0,0.5,0.2,1.0\n")
    return snapshot(folder)


def load_script():
    from cpgbench_scripts import optimize_cpg

    return optimize_cpg


def test_every_flag_has_help_with_its_default_and_no_project_history():
    ap = load_script().make_parser()
    assert issubclass(ap.formatter_class, argparse.ArgumentDefaultsHelpFormatter)
    for action in ap._actions:
        if action.dest != "help":
            assert action.help, action.option_strings
    p = cli("--help")
    assert p.returncode == 0, p.stderr
    text = " ".join(p.stdout.split())
    for shown in ("(default: thesis)", "(default: 30)", "(default: 12)", "(default: runs/cpg-{env}-{form}-s{seed})",
                  "(default: 2)", "(default: local)"):
        assert shown in text
    for word in ("session", "issue"):
        assert word not in text.lower()


def test_refuses_to_overwrite_an_existing_run(tmp_path):
    out = tmp_path / "run"
    before = fake_run(out)
    assert error_line(cli(*TINY, "--out", out)) == f"error: {out} {REFUSAL}"
    assert snapshot(out) == before


def test_default_out_names_env_form_and_seed_and_is_refused_when_it_holds_a_run(tmp_path):
    fake_run(tmp_path / "runs" / "cpg-ant-angular-s3", cpg={"form": "angular"}, seed=3)
    line = error_line(cli(*TINY, "--oscillator", "angular", "--seed", "3", cwd=tmp_path))
    assert line == f"error: {os.path.join('runs', 'cpg-ant-angular-s3')} {REFUSAL}"


BAD = [["--workers", "-1"], ["--workers", "100000"], ["--velocity-gain", "nan"], ["--position-gain", "0"],
       ["--reset-seeds", "-1"], ["--seed", "0"], ["--omegas", "inf"], ["--omegas", "-5"], ["--generations", "0"],
       ["--popsize", "0"], ["--sigma0", "0"], ["--ray-address", "host:6379"]]


@pytest.mark.parametrize("bad", BAD)
@pytest.mark.parametrize("resume", [False, True])
def test_a_rejected_argument_leaves_an_existing_folder_byte_identical(tmp_path, monkeypatch, bad, resume):
    out = tmp_path / "run"
    before = fake_run(out, omegas=(10.0,), reset_seeds=(0,), steps=50, popsize=4, generations=1)
    monkeypatch.setattr(sys, "argv", [SCRIPT, *TINY, *bad, "--out", str(out), *(["--resume"] if resume else [])])
    with pytest.raises(CpgbenchError):
        load_script().main()
    assert snapshot(out) == before


def test_a_rejected_resume_is_one_line_and_leaves_the_folder_byte_identical(tmp_path):
    out = tmp_path / "run"
    before = fake_run(out, omegas=(10.0,), reset_seeds=(0,), steps=50, popsize=4, generations=1)
    assert "--workers: must be >= 0, got -1" in error_line(cli(*TINY, "--workers", "-1", "--out", out, "--resume"))
    assert snapshot(out) == before


def test_resume_without_a_run_is_a_one_line_error(tmp_path):
    (tmp_path / "empty").mkdir()
    for out in (tmp_path / "empty", tmp_path / "absent"):
        assert "no optimizer state" in error_line(cli(*TINY, "--resume", "--out", out))
    assert not (tmp_path / "absent").exists() and os.listdir(tmp_path / "empty") == []


def test_resume_with_other_options_names_them_and_writes_nothing(tmp_path):
    out = tmp_path / "run"
    before = fake_run(out, omegas=(10.0,), reset_seeds=(0,), steps=50, popsize=4, generations=1)
    line = error_line(cli(*TINY, "--steps", "60", "--resume", "--out", out))
    assert "steps 50 there, 60 here" in line
    assert snapshot(out) == before


def test_the_next_commands_use_the_scripts_real_flags():
    res = {"best_fitness": 1.0, "best_generation": 1, "per_omega_progress": {"10.0": 1.0}}
    text = load_script().footer(res, "runs/my run")
    cmds = [shlex.split(x) for x in text.split("next:\n", 1)[1].splitlines()]
    assert [c[1] for c in cmds] == ["scripts/evaluate.py", "scripts/report.py", "scripts/gain_sensitivity.py"]
    for c in cmds:
        flag = "--cpgs" if "--cpgs" in c else "--cpg"  # report.py takes several
        assert c[c.index(flag) + 1] == "runs/my run/cpg.json"
        helptext = run_script(os.path.basename(c[1]), "--help").stdout
        for flag in (x for x in c if x.startswith("--")):
            assert flag in helptext, (c[1], flag)


@pytest.mark.sim
def test_a_tiny_run_reports_its_files_and_next_steps_records_serial_and_resumes(tmp_path):
    out = tmp_path / "run"
    p = cli(*TINY, "--out", out)
    assert p.returncode == 0, p.stderr[-2000:]
    lines = p.stdout.splitlines()
    assert lines[0].startswith("CMA-ES on the trot CPG, Eq. 2.1 in its thesis form (as printed: the cycle turns "
                               "at omega / r0")
    wrote = lines[lines.index("wrote:") + 1 : lines.index("next:")]
    names = {os.path.basename(x.strip()) for x in wrote}
    assert {"cpg.json", "history.csv", "convergence.png", "es_state.npz", "config.json"} <= names
    assert all(os.path.isfile(x.strip()) for x in wrote)
    nxt = "\n".join(lines[lines.index("next:") + 1 :])
    assert f"--cpg {out}/cpg.json --seeds 3 --out {out}/eval" in nxt and f"{out}/sensitivity" in nxt
    cfg = json.loads((out / "config.json").read_text())
    assert (cfg["executor"], cfg["workers"]) == ("serial", 0)
    prov = json.loads((out / "cpg.json").read_text())["provenance"]
    assert (prov["executor"], prov["workers"]) == ("serial", 0)
    bar = p.stderr.replace("\r", "\n")
    assert "4/4" in bar and "gen=1/1" in bar and "best=" in bar  # one tick per episode: 1 x 4 x 1 x 1

    before = snapshot(out)
    assert error_line(cli(*TINY, "--out", out)) == f"error: {out} {REFUSAL}"
    assert snapshot(out) == before

    p = cli(*TINY[:1], "2", *TINY[2:], "--out", out, "--resume")
    assert p.returncode == 0, p.stderr[-2000:]
    assert len((out / "history.csv").read_text().splitlines()) == 3


def test_the_library_refuses_a_folder_that_holds_a_run_too(tmp_path):
    from baselines.optimize import optimize

    out = tmp_path / "run"
    before = fake_run(out)
    with pytest.raises(CpgbenchError, match=REFUSAL):
        optimize(OptimizeConfig(), str(out), workers=0, executor_kind="serial", progress=False)
    assert snapshot(out) == before
