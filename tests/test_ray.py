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
