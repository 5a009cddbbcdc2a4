import pytest

ray = pytest.importorskip("ray")

from cpgbench.controllers import SinusoidConfig, SinusoidController  # noqa: E402
from cpgbench.evaluator import evaluate  # noqa: E402
from cpgbench.executor import make_executor  # noqa: E402


@pytest.mark.ray
@pytest.mark.sim
def test_ray_executor_gives_the_same_records_as_serial():
    ctrl = SinusoidController(SinusoidConfig(position_gain=0.1))
    a = evaluate(ctrl, [12.0, 20.0], seeds=[0, 1], steps=80)
    ex = make_executor("ray", workers=2)
    try:
        b = evaluate(ctrl, [12.0, 20.0], seeds=[0, 1], steps=80, executor=ex)
    finally:
        ex.close()
        ray.shutdown()
    assert [(r["omega"], r["seed"], r["progress_return"]) for r in a] == [
        (r["omega"], r["seed"], r["progress_return"]) for r in b]


@pytest.mark.ray
@pytest.mark.slow
def test_small_cmaes_is_identical_on_serial_local_and_ray(tmp_path):
    from baselines.optimize import OptimizeConfig, optimize

    cfg = OptimizeConfig(omegas=(10.0, 25.0), reset_seeds=(0,), steps=40, popsize=4, generations=2)
    res = {}
    for kind in ("serial", "local", "ray"):
        res[kind] = optimize(cfg, str(tmp_path / kind), workers=2, executor_kind=kind, progress=False)
    ray.shutdown()
    assert res["serial"]["params"] == res["local"]["params"] == res["ray"]["params"]
    assert res["serial"]["best_fitness"] == res["local"]["best_fitness"] == res["ray"]["best_fitness"]


def _die_once(task):
    import os

    if task["i"] == 1 and not os.path.exists(task["flag"]):
        open(task["flag"], "w").close()
        os._exit(1)  # the actor's process dies mid-study
    return task["i"] * 10


@pytest.mark.ray
@pytest.mark.slow
def test_ray_executor_retries_a_dead_actors_tasks(tmp_path, capsys):
    import sys

    from ray import cloudpickle

    cloudpickle.register_pickle_by_value(sys.modules[__name__])  # Ray's workers cannot import the test module
    tasks = [{"i": i, "flag": str(tmp_path / "died")} for i in range(4)]
    ex = make_executor("ray", workers=2)
    try:
        assert ex.map(_die_once, tasks) == [0, 10, 20, 30]
    finally:
        ex.close()
        ray.shutdown()
    assert (tmp_path / "died").exists()
    assert "warning: a ray worker died" in capsys.readouterr().err
