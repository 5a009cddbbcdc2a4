import numpy as np
import pytest

from cpgbench.controllers import SinusoidConfig, SinusoidController
from cpgbench.errors import CpgbenchError
from cpgbench.evaluator import COLUMNS, evaluate, read_csv, write_csv
from cpgbench.executor import make_executor

REQUIRED = ("controller", "env", "omega", "seed", "steps", "progress_return", "total_return", "mean_abs_torque",
            "mean_sq_torque", "mean_power", "cycle_omega", "observed_omega", "duty_factor", "distance_x", "fell")


@pytest.mark.sim
@pytest.mark.parametrize("env_id", ["AntBulletEnv-v0", "HalfCheetahBulletEnv-v0"])
def test_evaluator_end_to_end_writes_the_columns(tmp_path, env_id):
    ctrl = SinusoidController(SinusoidConfig(env_id=env_id, position_gain=0.1))
    recs = evaluate(ctrl, [15.0], seeds=[0], steps=200)
    assert len(recs) == 1
    path = tmp_path / "eval.csv"
    write_csv(recs, str(path))
    back = read_csv(str(path))
    assert set(REQUIRED) <= set(back[0]) and list(back[0]) == list(COLUMNS)
    r = back[0]
    assert r["env"] == env_id and r["omega"] == 15.0 and r["cycle_omega"] == 15.0
    assert r["mean_abs_torque"] > 0 and r["mean_power"] > 0
    assert r["episode_steps"] == 200 or r["fell"]


@pytest.mark.sim
@pytest.mark.parametrize("omega", [15.0, 20.0, 25.0])
def test_gait_frequency_matches_the_driving_frequency_on_real_rollouts(omega):
    """The open-loop sinusoid's phase is known: its contact-based gait frequency is omega."""
    ctrl = SinusoidController(SinusoidConfig(position_gain=0.1))
    recs = evaluate(ctrl, [omega], seeds=[0, 1], steps=1000)
    for r in recs:
        assert not r["fell"]
        assert r["observed_omega"] == pytest.approx(omega, rel=0.1)


@pytest.mark.sim
def test_serial_and_local_executors_agree():
    ctrl = SinusoidController(SinusoidConfig(position_gain=0.1))
    a = evaluate(ctrl, [12.0, 20.0], seeds=[0, 1], steps=100)
    with make_executor("local", workers=2) as ex:
        b = evaluate(ctrl, [12.0, 20.0], seeds=[0, 1], steps=100, executor=ex)
    assert [r["progress_return"] for r in a] == [r["progress_return"] for r in b]
    assert [(r["omega"], r["seed"]) for r in a] == [(12.0, 0), (12.0, 1), (20.0, 0), (20.0, 1)]


def test_bad_grid():
    ctrl = SinusoidController()
    with pytest.raises(CpgbenchError, match="omega"):
        evaluate(ctrl, [0.0])
    with pytest.raises(CpgbenchError, match="empty"):
        evaluate(ctrl, [])
    with pytest.raises(CpgbenchError, match="executor"):
        make_executor("nope")
    assert np.isfinite(ctrl.cycle_omega(10.0))


def _die_once(task):
    import os

    flag = task["flag"]
    if task["i"] == 1 and not os.path.exists(flag):
        open(flag, "w").close()
        os._exit(1)  # the worker process dies mid-study
    return task["i"] * 10


def test_local_executor_survives_a_dead_worker(tmp_path):
    tasks = [{"i": i, "flag": str(tmp_path / "died")} for i in range(4)]
    with make_executor("local", workers=2) as ex:
        assert ex.map(_die_once, tasks) == [0, 10, 20, 30]
    assert (tmp_path / "died").exists()
