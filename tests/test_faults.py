"""Faults end cleanly: two writers never tear a file, a second run on a folder is refused while the first
lives, a killed command leaves no worker behind, damaged state files and a full disk are one-line errors, a
stored file's bad field is a one-line error naming the file and the field, a damaged CMA-ES state falls back on
the one before it, and nothing that existed before is changed."""

import errno
import json
import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
from clirun import run_script

from cpgbench.errors import CpgbenchError
from cpgbench.io import LOCK_NAME, atomic_write_json, run_lock


def snapshot(folder) -> dict:
    out = {}
    for dirpath, _, files in os.walk(folder):
        for f in files:
            path = os.path.join(dirpath, f)
            out[os.path.relpath(path, folder)] = open(path, "rb").read()
    return out


def test_two_writers_never_tear_a_file_and_leave_no_temporary_files(tmp_path):
    path = str(tmp_path / "state.json")
    atomic_write_json(path, {"writer": -1, "data": []})
    errors, seen = [], set()

    def write(k):
        try:
            for i in range(150):
                atomic_write_json(path, {"writer": k, "data": list(range(i % 50 * 20))})
        except Exception as exc:  # noqa: BLE001 - any failure of a writer fails the test
            errors.append(exc)

    writers = [threading.Thread(target=write, args=(k,)) for k in range(2)]
    for t in writers:
        t.start()
    while any(t.is_alive() for t in writers):
        with open(path) as f:
            seen.add(json.load(f)["writer"])  # always whole JSON: the old file or the new one
    for t in writers:
        t.join()
    assert not errors
    assert os.listdir(tmp_path) == ["state.json"]
    assert seen <= {-1, 0, 1}


def test_a_second_run_on_a_folder_is_refused_while_the_first_lives_and_a_dead_ones_lock_is_taken_over(tmp_path):
    owner = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        (tmp_path / LOCK_NAME).write_text(f"{owner.pid}\n")
        with pytest.raises(CpgbenchError, match=f"in use by another run \\(pid {owner.pid}\\)"):
            with run_lock(str(tmp_path)):
                pass
    finally:
        owner.kill()
        owner.wait()
    with run_lock(str(tmp_path)):  # its owner is gone: the lock is taken over
        assert (tmp_path / LOCK_NAME).read_text().strip() == str(os.getpid())
    assert not (tmp_path / LOCK_NAME).exists()


def test_training_into_a_folder_another_run_holds_is_one_line_and_changes_nothing(tmp_path):
    owner = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        out = tmp_path / "run"
        out.mkdir()
        (out / LOCK_NAME).write_text(f"{owner.pid}\n")
        before = snapshot(out)
        p = run_script("train_learned", "--variant", "mlp", "--timesteps", 128, "--num-envs", 2, "--n-steps", 64,
                       "--minibatches", 4, "--workers", 0, "--out", out)
        assert p.returncode == 2 and p.stderr.strip() == (
            f"error: {out} is in use by another run (pid {owner.pid}); wait for it or choose another --out")
        assert snapshot(out) == before
    finally:
        owner.kill()
        owner.wait()


def _children(pid: int) -> list[int]:
    found = []
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                with open(f"/proc/{d}/stat") as f:
                    fields = f.read().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid:
                found.append(int(d))
    return found


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="workers die with their parent on Linux")
@pytest.mark.parametrize("what", ["pool", "vector"])
def test_a_killed_command_leaves_no_worker_behind(what):
    start = {"pool": "from cpgbench.executor import LocalExecutor; ex = LocalExecutor(2); ex._get_pool()",
             "vector": "from cpgbench.vector import BatchVectorEnv; v = BatchVectorEnv('AntBulletEnv-v0', 4, "
                       "workers=3); v.reset(seed=0)"}[what]
    parent = subprocess.Popen([sys.executable, "-c", f"{start}; print('ready', flush=True); import time; "
                               "time.sleep(120)"], stdout=subprocess.PIPE, text=True)
    try:
        assert parent.stdout.readline().strip() == "ready"
        workers = [c for c in _children(parent.pid) if _alive(c)]
        assert len(workers) >= 2
    finally:
        parent.send_signal(signal.SIGKILL)
        parent.wait()
    deadline = time.time() + 20
    while time.time() < deadline and any(_alive(w) for w in workers):
        time.sleep(0.2)
    assert not any(_alive(w) for w in workers)


def test_damaged_cmaes_state_is_one_line_and_changes_nothing(tmp_path):
    from baselines.optimize import OptimizeConfig, optimize

    cfg = OptimizeConfig(omegas=(10.0,), reset_seeds=(0,), steps=20, popsize=2, generations=1)
    out = tmp_path / "run"
    optimize(cfg, str(out), workers=0, executor_kind="serial", progress=False)
    state = out / "es_state.npz"
    state.write_bytes(state.read_bytes()[: state.stat().st_size // 2])
    before = snapshot(out)
    p = run_script("optimize_cpg", "--omegas", 10, "--reset-seeds", 0, "--steps", 20, "--popsize", 2,
                   "--generations", 2, "--workers", 0, "--out", out, "--resume")
    assert p.returncode == 2 and "es_state.npz is damaged" in p.stderr and len(p.stderr.strip().splitlines()) == 1
    assert snapshot(out) == before
    (out / "history.csv").unlink()
    np.savez(state, X=np.zeros((1, 2, 9)), F=np.zeros((1, 2)), P=np.zeros((1, 2, 1)))
    p = run_script("optimize_cpg", "--omegas", 10, "--reset-seeds", 0, "--steps", 20, "--popsize", 2,
                   "--generations", 2, "--workers", 0, "--out", out, "--resume")
    assert p.returncode == 2 and "history.csv is missing or damaged" in p.stderr


def test_a_cut_checkpoint_is_named_on_resume(tmp_path):
    from learned.config import TrainConfig
    from learned.trainer import train

    out = tmp_path / "run"
    train(TrainConfig(variant="mlp", timesteps=128, num_envs=2, n_steps=64, minibatches=4, workers=0), str(out),
          progress=False)
    ck = out / "checkpoint.pt"
    ck.write_bytes(ck.read_bytes()[:1000])
    before = snapshot(out)
    p = run_script("train_learned", "--variant", "mlp", "--timesteps", 256, "--num-envs", 2, "--n-steps", 64,
                   "--minibatches", 4, "--workers", 0, "--out", out, "--resume")
    assert p.returncode == 2 and f"{ck} is not a loadable checkpoint" in p.stderr
    assert snapshot(out) == before


def test_a_full_disk_is_one_line_and_leaves_no_partial_file(tmp_path, monkeypatch):
    import torch

    def full(*_a, **_k):
        raise OSError(errno.ENOSPC, "No space left on device", str(tmp_path / "run" / "checkpoint.pt"))

    monkeypatch.setattr(torch, "save", full)
    p = run_script("train_learned", "--variant", "mlp", "--timesteps", 128, "--num-envs", 2, "--n-steps", 64,
                   "--minibatches", 4, "--workers", 0, "--out", tmp_path / "run")
    assert p.returncode == 2
    assert p.stderr.strip().splitlines()[-1] == f"error: could not write {tmp_path / 'run' / 'checkpoint.pt'}: " \
                                                "the disk is full"
    assert not [f for f in os.listdir(tmp_path / "run") if "tmp" in f]


@pytest.mark.parametrize("script, args", [
    ("train_learned", ["--variant", "mlp", "--timesteps", 128, "--num-envs", 2, "--n-steps", 64, "--workers", 0]),
    ("optimize_cpg", ["--popsize", 2, "--generations", 1, "--omegas", 10, "--reset-seeds", 0, "--steps", 20,
                      "--workers", 0]),
])
def test_a_disk_too_full_for_a_run_is_one_line_before_any_compute(script, args, tmp_path, monkeypatch):
    """A disk with less free space than a run folder needs: refused up front, nothing written."""
    real = os.statvfs

    class Nearly(tuple):  # statvfs of the real disk with 10 MB free
        def __getattr__(self, name):
            st = real(str(tmp_path))
            return 10 * 2**20 // st.f_frsize if name == "f_bavail" else getattr(st, name)

    monkeypatch.setattr(os, "statvfs", lambda _p: Nearly())
    p = run_script(script, *args, "--out", tmp_path / "run")
    assert p.returncode == 2
    assert p.stderr.strip().splitlines()[-1] == (f"error: --out {tmp_path / 'run'}: only 10 MB free on its disk; a run "
                                                 "needs at least 64 MB")
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("args, message", [
    (["evaluate", "--controller", "cpg", "--cpg", "x.json", "--workers", "100000", "--out", "{tmp}/x"],
     "--workers 100000 is more than"),
    (["evaluate", "--controller", "cpg", "--cpg", "x.json", "--seeds", "0", "--out", "{tmp}/x"],
     "--seeds must be >= 1"),
    (["evaluate", "--controller", "cpg", "--cpg", "x.json", "--omegas", "300", "--out", "{tmp}/x"],
     "omega 300 rad/s is above 190 rad/s"),
    (["train_learned", "--num-envs", "0", "--out", "{tmp}/x"], "num_envs must be a whole number >= 1"),
    (["train_learned", "--checkpoint-every", "0", "--out", "{tmp}/x"], "checkpoint_every must be a whole number"),
    (["train_learned", "--lr", "nan", "--out", "{tmp}/x"], "lr must be a finite number"),
    (["train_learned", "--lr", "-1", "--out", "{tmp}/x"], "lr must be > 0"),
    (["train_learned", "--seed", "-1", "--out", "{tmp}/x"], "seed must be a whole number >= 0"),
    (["train_learned", "--omegas", "10", "1e6", "--out", "{tmp}/x"], "above 190 rad/s"),
    (["train_learned", "--workers", "-1", "--out", "{tmp}/x"], "argument --workers: must be >= 0, got -1"),
    (["train_learned", "--gamma", "1.5", "--out", "{tmp}/x"], "gamma must lie in (0, 1]"),
])
def test_bad_arguments_are_one_line_before_any_write(args, message, tmp_path):
    p = run_script(*(a.replace("{tmp}", str(tmp_path)) for a in args))
    lines = p.stderr.strip().splitlines()
    assert p.returncode == 2 and len(lines) == 1 and lines[0].startswith("error: ") and message in lines[0], p.stderr
    assert not (tmp_path / "x").exists()


# ---------------------------------------------------------------------------------- stored files, field by field
ZOO = os.path.join(os.path.dirname(__file__), "..", "zoo")


def one_error_line(p) -> str:
    lines = [x for x in p.stderr.splitlines() if x.strip() and not x.startswith("pybullet build time")]
    assert p.returncode == 2 and len(lines) == 1 and lines[0].startswith("error: "), p.stderr[-2000:]
    return lines[0]


def _cpg_json(tmp_path, change) -> str:
    data = json.loads(open(os.path.join(ZOO, "cpg-thesis", "cpg.json")).read())
    change(data)
    path = tmp_path / "cpg.json"
    path.write_text(json.dumps(data))
    return str(path)


@pytest.mark.parametrize("change, message", [
    (lambda d: d["params"].update(hip_amp_front="abc"), "params.hip_amp_front must be a finite number, got 'abc'"),
    (lambda d: d["params"].update(hip_amp_front=True), "params.hip_amp_front must be a finite number, got True"),
    (lambda d: d["params"].update(hip_amp_front=float("nan")), "params.hip_amp_front must be a finite number, got nan"),
    (lambda d: d["params"].update(ankle_phase=4.0), "params.ankle_phase must be in [-3.14159, 3.14159], got 4.0"),
    (lambda d: d["params"].update(speed=1.0), "params has unknown key speed (known: ankle_amp_front, "),
    (lambda d: d["config"].update(substeps=10.5), "config.substeps must be a whole number, got 10.5"),
    (lambda d: d["config"].update(substeps=0), "config.substeps must be >= 1, got 0"),
    (lambda d: d["config"].update(r0=0), "config.r0 must be > 0, got 0"),
    (lambda d: d["config"].update(r0=float("inf")), "config.r0 must be a finite number, got inf"),
    (lambda d: d["config"].update(coupling=-1.0), "config.coupling must be >= 0, got -1.0"),
    (lambda d: d["config"].update(position_gain=0.0), "config.position_gain must be > 0, got 0.0"),
    (lambda d: d["config"].update(velocity_gain="0.5"), "config.velocity_gain must be a finite number, got '0.5'"),
    (lambda d: d["config"].update(form=1), "config.form must be a string, got 1"),
    (lambda d: d["config"].update(form="polar"), "config.form must be one of thesis, angular, got 'polar'"),
    (lambda d: d["config"].update(substep=10), "config has unknown key substep (known: "),
    (lambda d: d.update(config=[1, 2]), "config must be an object, got a list (2 items)"),
    (lambda d: d.update(params=[]), "params must be an object, got a list (0 items)"),
    (lambda d: d.update(env=["AntBulletEnv-v0"]), "env must be a string, got a list (1 item)"),
    (lambda d: d["optimize"].update(omegas=10), "optimize.omegas must be a list, got 10"),
])
def test_a_bad_field_of_a_cpg_json_is_named_with_its_file(tmp_path, change, message):
    from baselines.cpg import load_cpg

    path = _cpg_json(tmp_path, change)
    with pytest.raises(CpgbenchError) as e:
        load_cpg(path)
    assert str(e.value).startswith(f"{path}: {message}") and "\n" not in str(e.value)


def test_every_shipped_cpg_loads_and_a_clipped_or_gait_naming_file_too(tmp_path):
    import glob

    from baselines.cpg import load_cpg

    shipped = glob.glob(os.path.join(ZOO, "*", "cpg.json"))
    assert len(shipped) >= 3 and all(load_cpg(p).params for p in shipped)
    assert load_cpg(_cpg_json(tmp_path, lambda d: d["params"].update(hip_amp_front=0.7 + 1e-12))).params[
        "hip_amp_front"] == 0.7 + 1e-12  # a value clipped to a bound, within 1e-9
    assert load_cpg(_cpg_json(tmp_path, lambda d: d["config"].update(gait="trot"))).config.gait == "trot"


def test_evaluate_with_a_bad_cpg_file_or_a_folder_is_one_line_and_writes_nothing(tmp_path):
    bad = _cpg_json(tmp_path, lambda d: d["config"].update(substeps=10.5))
    line = one_error_line(run_script("evaluate", "--controller", "cpg", "--cpg", bad, "--out", tmp_path / "x"))
    assert line == f"error: {bad}: config.substeps must be a whole number, got 10.5"
    line = one_error_line(run_script("evaluate", "--controller", "cpg", "--cpg", tmp_path, "--out", tmp_path / "x"))
    assert line == f"error: {tmp_path} is not a CPG JSON file (it is a folder)"
    assert not (tmp_path / "x").exists()


# ------------------------------------------------------------------------- a CMA-ES run's config.json on --resume
TINY_ES = ["--omegas", 10, "--reset-seeds", 0, "--steps", 20, "--popsize", 2, "--workers", 0]


def _es_run(folder, text: str) -> dict:
    """A run folder as a first generation leaves it, with config.json's text ``text``."""
    folder.mkdir()
    (folder / "config.json").write_text(text)
    (folder / "history.csv").write_text("generation,evaluations,best_fitness,gen_best,gen_mean,sigma,wall_s\n")
    return snapshot(folder)


def _stored_es_config() -> dict:
    from dataclasses import asdict

    from baselines.optimize import OptimizeConfig

    cfg = OptimizeConfig(omegas=(10.0,), reset_seeds=(0,), steps=20, popsize=2, generations=1)
    return {"optimize": json.loads(json.dumps(asdict(cfg))), "workers": 0, "executor": "serial"}


def _with(change):
    d = _stored_es_config()
    change(d)
    return json.dumps(d)


@pytest.mark.parametrize("text, message", [
    (_with(lambda d: d["optimize"].pop("steps")), "{cfg}: optimize.steps is missing"),
    (_with(lambda d: d["optimize"].pop("cpg")), "{cfg}: optimize.cpg is missing"),
    (_with(lambda d: d["optimize"]["cpg"].pop("substeps")), "{cfg}: optimize.cpg.substeps is missing"),
    (_with(lambda d: d["optimize"].update(steps="20")), "{cfg}: optimize.steps must be a whole number, got '20'"),
    (_with(lambda d: d["optimize"].update(steps=20.5)), "{cfg}: optimize.steps must be a whole number, got 20.5"),
    (_with(lambda d: d["optimize"].update(popsize=True)), "{cfg}: optimize.popsize must be a whole number, got True"),
    (_with(lambda d: d["optimize"].update(omegas=[10.0, "x"])), "{cfg}: optimize.omegas[1] must be a finite number"),
    (_with(lambda d: d["optimize"].update(reset_seeds=0)), "{cfg}: optimize.reset_seeds must be a list, got 0"),
    (_with(lambda d: d["optimize"].update(cpg=[])), "{cfg}: optimize.cpg must be an object, got a list (0 items)"),
    (_with(lambda d: d["optimize"]["cpg"].update(r0="2.4")), "{cfg}: optimize.cpg.r0 must be a finite number"),
    (_with(lambda d: d["optimize"].update(bogus=1)), "{cfg}: optimize has unknown key bogus"),
    (_with(lambda d: d.update(optimize=[1])), "{cfg}: optimize must be an object, got a list (1 item)"),
    (_with(lambda d: d.pop("optimize")), "{cfg}: optimize is missing"),
    (_with(lambda d: None).replace('"sigma0": 0.2', '"sigma0": NaN'), "{cfg}: optimize.sigma0 must be a finite "
                                                                     "number, got nan"),
    ("NaN", "{cfg} must be an object, got nan"),
    ("[]", "{cfg} must be an object, got a list (0 items)"),
    (_with(lambda d: None)[:60], "{cfg} is not a CMA-ES run's config (Expecting"),
    (_with(lambda d: d["optimize"].update(popsize=1)), "{cfg}: popsize must be >= 2 for CMA-ES"),
])
def test_a_damaged_cmaes_config_is_one_line_naming_the_file_and_the_field_and_changes_nothing(tmp_path, text,
                                                                                              message):
    out = tmp_path / "run"
    before = _es_run(out, text)
    line = one_error_line(run_script("optimize_cpg", *TINY_ES, "--generations", 2, "--out", out, "--resume"))
    assert line.startswith("error: --resume: " + message.format(cfg=out / "config.json")), line
    assert snapshot(out) == before


def test_a_config_written_before_the_objective_and_the_gait_existed_passes_the_resume_checks(tmp_path):
    old = _stored_es_config()
    del old["optimize"]["objective"], old["optimize"]["cpg"]["gait"]
    out = tmp_path / "run"
    before = _es_run(out, json.dumps(old))
    line = one_error_line(run_script("optimize_cpg", *TINY_ES, "--generations", 2, "--out", out, "--resume"))
    assert line == f"error: --resume: {out} has history.csv but no es_state.npz; the state is lost"  # the next check
    assert snapshot(out) == before


# ------------------------------------------------------------- CMA-ES: the state before a damaged one is kept
def _es_arrays(folder) -> dict:
    with np.load(folder / "es_state.npz") as z:
        return {k: z[k] for k in ("X", "F", "P")}


@pytest.mark.sim
def test_a_resume_over_a_damaged_cmaes_state_falls_back_on_the_one_before_and_ends_as_an_uninterrupted_run(
        tmp_path):
    from dataclasses import replace

    from baselines.optimize import PREV_STATE, OptimizeConfig, optimize

    cfg = OptimizeConfig(omegas=(10.0,), reset_seeds=(0,), steps=20, popsize=2, generations=3)
    a = optimize(cfg, str(tmp_path / "a"), workers=0, executor_kind="serial", progress=False)
    out = tmp_path / "b"
    optimize(replace(cfg, generations=2), str(out), workers=0, executor_kind="serial", progress=False)
    with np.load(out / PREV_STATE) as z:
        assert len(z["F"]) == 1  # the state before the last write: generation 1
    state = out / "es_state.npz"
    state.write_bytes(state.read_bytes()[: state.stat().st_size // 2])
    prev_before = (out / PREV_STATE).read_bytes()
    p = run_script("optimize_cpg", *TINY_ES, "--generations", 2, "--out", out, "--resume")
    warnings = [x for x in p.stderr.splitlines() if x.startswith("warning:")]
    assert p.returncode == 0, p.stderr[-2000:]
    assert warnings == [f"warning: {state} is damaged (BadZipFile); resuming from the state before it, "
                        f"{out / PREV_STATE} (generation 2 is run again)"]
    assert (out / PREV_STATE).read_bytes() == prev_before  # the damaged file was not kept as the one to fall back on
    p = run_script("optimize_cpg", *TINY_ES, "--generations", 3, "--out", out, "--resume")
    assert p.returncode == 0 and "warning:" not in p.stderr, p.stderr[-2000:]
    b = json.loads((out / "cpg.json").read_text())
    for key in ("params", "best_fitness", "best_generation", "per_omega_progress"):
        assert b[key] == a[key], key
    for k, v in _es_arrays(tmp_path / "a").items():
        np.testing.assert_array_equal(_es_arrays(out)[k], v)
    strip = lambda f: [r.rsplit(",", 1)[0] for r in f.read_text().splitlines()]  # noqa: E731 - wall_s aside
    assert strip(out / "history.csv") == strip(tmp_path / "a" / "history.csv")


@pytest.mark.sim
def test_a_damaged_cmaes_state_with_a_damaged_one_before_it_is_one_line_and_changes_nothing(tmp_path):
    from baselines.optimize import PREV_STATE, OptimizeConfig, optimize

    cfg = OptimizeConfig(omegas=(10.0,), reset_seeds=(0,), steps=20, popsize=2, generations=2)
    out = tmp_path / "run"
    optimize(cfg, str(out), workers=0, executor_kind="serial", progress=False)
    for name in ("es_state.npz", PREV_STATE):
        (out / name).write_bytes(b"not a state")
    before = snapshot(out)
    line = one_error_line(run_script("optimize_cpg", *TINY_ES, "--generations", 3, "--out", out, "--resume"))
    assert line == (f"error: --resume: {out / 'es_state.npz'} is damaged (ValueError), and so is {out / PREV_STATE} "
                    "(ValueError); the run cannot continue from them")
    assert snapshot(out) == before


# -------------------------------------------------------------------------------------- learned checkpoints
def _checkpoint(tmp_path, change) -> str:
    import torch

    ck = torch.load(os.path.join(ZOO, "ant-mlp", "checkpoint.pt"), map_location="cpu", weights_only=True)
    change(ck)
    path = tmp_path / "checkpoint.pt"
    torch.save(ck, path)
    return str(path)


@pytest.mark.parametrize("change, message", [
    (lambda ck: ck["config"].pop("env_id"), "{ck}: its config has no env_id; a checkpoint must name its robot"),
    (lambda ck: ck["config"].pop("variant"), "{ck}: its config has no variant; a checkpoint must name its robot"),
    (lambda ck: ck["config"].update(hidden="256"), "{ck}: hidden must be a whole number, got '256'"),
    (lambda ck: ck["config"].update(num_envs="8"), "{ck}: num_envs must be a whole number, got '8'"),
    (lambda ck: ck["config"].update(num_envs=8.0), "{ck}: num_envs must be a whole number, got 8.0"),
    (lambda ck: ck["config"].update(warmup_start="0.2"), "{ck}: warmup_start must be a finite number, got '0.2'"),
    (lambda ck: ck["config"].update(omegas=10), "{ck}: omegas must be a list, got 10"),
    (lambda ck: ck["config"].update(omega_range=[8.0]), "{ck}: omega_range must be a list of 2 items, got 1"),
    (lambda ck: ck.pop("model"), "{ck} is not a cpgbench checkpoint (no model)"),
    (lambda ck: ck.update(model=[1]), "{ck}: its model must be a mapping, got list"),
    (lambda ck: ck.update(config=[1]), "{ck}: its config must be a mapping, got list"),
    (lambda ck: ck["model"].pop("log_std"), "{ck}: its weights do not fit its config (RuntimeError)"),
    (lambda ck: ck["config"].update(hidden=32), "{ck}: its weights do not fit its config (RuntimeError)"),
    (lambda ck: ck.update(normalizer={}), "{ck}: its normalizer is damaged or not of AntBulletEnv-v0's observation"),
])
def test_a_bad_checkpoint_is_one_line_naming_the_field_and_writes_nothing(tmp_path, change, message):
    path = _checkpoint(tmp_path, change)
    line = one_error_line(run_script("evaluate", "--controller", "learned", "--checkpoint", path,
                                     "--out", tmp_path / "x"))
    assert line.startswith("error: " + message.format(ck=path)), line
    assert not (tmp_path / "x").exists()


def test_every_shipped_checkpoint_still_loads():
    import glob

    from learned.policy import LearnedController

    shipped = glob.glob(os.path.join(ZOO, "*", "checkpoint.pt"))
    assert len(shipped) >= 10 and all(LearnedController(p).cfg for p in shipped)


# ---------------------------------------------------------------------------------- gain_sensitivity --replot
def test_replot_without_the_study_is_one_line_and_writes_nothing(tmp_path):
    for out in (tmp_path / "absent", tmp_path):
        line = one_error_line(run_script("gain_sensitivity", "--replot", "--out", out))
        assert line == (f"error: --replot: no {out / 'sensitivity.csv'} to redraw (run the study into {out} first, "
                        "without --replot)")
    assert not (tmp_path / "absent").exists() and os.listdir(tmp_path) == []
    (tmp_path / "sensitivity.csv").write_text("controller,omega,gain_scale\n")
    assert one_error_line(run_script("gain_sensitivity", "--replot", "--out", tmp_path)).endswith("holds no rows")
    (tmp_path / "sensitivity.csv").write_text("controller,omega,gain_scale\ncpg,10,1.0\n")
    assert one_error_line(run_script("gain_sensitivity", "--replot", "--out", tmp_path)).endswith(
        "is not a sensitivity CSV (no column relative_progress, mean_abs_torque)")
    assert os.listdir(tmp_path) == ["sensitivity.csv"]


# ------------------------------------------------------------------ one evaluation or selection per --out folder
@pytest.mark.parametrize("command", [
    ["evaluate", "--controller", "cpg", "--cpg", os.path.join(ZOO, "cpg-angular", "cpg.json"), "--omegas", 10,
     "--seeds", 1, "--steps", 20, "--workers", 0],
    ["select_checkpoint", "--checkpoints", os.path.join(ZOO, "ant-mlp", "checkpoint.pt"), "--omegas", 10,
     "--seeds", 1, "--steps", 20, "--workers", 0],
])
def test_a_second_run_into_an_evaluation_or_selection_folder_is_one_line_and_changes_nothing(tmp_path, command):
    owner = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        out = tmp_path / "out"
        out.mkdir()
        (out / "eval.csv").write_text("kept\n")
        (out / LOCK_NAME).write_text(f"{owner.pid}\n")
        before = snapshot(out)
        line = one_error_line(run_script(*command, "--out", out))
        assert line == f"error: {out} is in use by another run (pid {owner.pid}); wait for it or choose another --out"
        assert snapshot(out) == before
    finally:
        owner.kill()
        owner.wait()
