"""Faults end cleanly: two writers never tear a file, a second run on a folder is refused while the first
lives, a killed command leaves no worker behind, damaged state files and a full disk are one-line errors, and
nothing that existed before is changed."""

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
