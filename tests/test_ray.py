import pytest

ray = pytest.importorskip("ray")

from cpgbench.controllers import SinusoidConfig, SinusoidController  # noqa: E402
from cpgbench.evaluator import evaluate  # noqa: E402
from cpgbench.executor import make_executor, process_tree  # noqa: E402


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


@pytest.mark.ray
@pytest.mark.slow
def test_a_killed_driver_leaves_no_ray_process_behind(tmp_path):
    """kill -9 of a driver that started a local Ray instance: its reaper ends GCS, raylet, workers and agents."""
    import json
    import os
    import signal
    import subprocess
    import sys
    import time

    code = ("import json, sys, ray\n"
            "from cpgbench.executor import make_executor\n"
            "ex = make_executor('ray', workers=1)\n"
            "assert ex.map(abs, [-1, -2]) == [1, 2]\n"
            "node = ray._private.worker._global_node\n"
            "print(json.dumps([p.process.pid for ps in node.all_processes.values() for p in ps]), flush=True)\n"
            "sys.stdin.read()\n")
    root = os.path.join(os.path.dirname(__file__), "..")
    driver = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                              text=True, cwd=root)
    pids = json.loads(driver.stdout.readline())
    time.sleep(3)  # the reaper takes the process tree every second
    pids = sorted(set(pids) | process_tree([driver.pid]) - {driver.pid})  # with the raylet's workers, agents
    assert len(pids) > 5 and all(_alive(p) for p in pids)
    driver.send_signal(signal.SIGKILL)
    driver.wait()
    deadline = time.time() + 30
    while time.time() < deadline and any(_alive(p) for p in pids):
        time.sleep(0.5)
    assert not [p for p in pids if _alive(p)]


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"  # a zombie has ended
    except OSError:
        return False

