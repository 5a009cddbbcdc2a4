import json
import os

import gymnasium
import numpy as np
import pytest

from baselines.cpg import DT, FORMS, CPGConfig, CPGController, cpg_derivative, load_cpg, trot_phases
from baselines.optimize import INITIAL_PARAMS, OptimizeConfig, optimize
from cpgbench.envs import make_env
from cpgbench.errors import CpgbenchError
from cpgbench.evaluator import evaluate, read_csv

ZOO = os.path.join(os.path.dirname(__file__), "..", "zoo")


@pytest.mark.parametrize("form", FORMS)
def test_inlined_oscillator_step_matches_the_documented_equations(form):
    cfg = CPGConfig(form=form)
    c = CPGController(INITIAL_PARAMS, cfg)
    c.omega = 17.0
    s0 = np.random.default_rng(0).normal(size=(4, 2))
    c.state = s0.copy()
    c.step_oscillators()
    ref = s0
    for _ in range(cfg.substeps):
        ref = ref + DT / cfg.substeps * cpg_derivative(ref, 17.0, cfg)
    np.testing.assert_allclose(c.state, ref, atol=1e-12)


@pytest.mark.parametrize("seed", range(5))
def test_random_initial_states_lock_into_the_trot_within_a_few_cycles(seed):
    rng = np.random.default_rng(seed)
    c = CPGController(INITIAL_PARAMS, CPGConfig(form="thesis"))
    c.omega = 10.0
    c.state = rng.normal(size=(4, 2)) * 2
    period_steps = int(2 * np.pi / c.cycle_omega(10.0) / DT)  # ~92 control steps
    for _ in range(3 * period_steps):
        c.step_oscillators()
    ph = trot_phases(c.state)
    d = np.angle(np.exp(1j * (ph - ph[0])))
    np.testing.assert_allclose(np.abs(d), [0, np.pi, 0, np.pi], atol=0.05)  # (1,3) in phase, (2,4) opposite
    np.testing.assert_allclose(np.hypot(*c.state.T), 2.4, rtol=0.02)


def test_cycle_omega_is_the_discrete_oscillators_frequency():
    for form in FORMS:
        c = CPGController(INITIAL_PARAMS, CPGConfig(form=form))
        c.reset(20.0, 0)
        n = 2000
        angles = []
        for _ in range(n):
            c.step_oscillators()
            angles.append(np.arctan2(c.state[0, 1], c.state[0, 0]))
        rate = (np.unwrap(angles)[-1] - np.unwrap(angles)[0]) / ((n - 1) * DT)
        assert rate == pytest.approx(c.cycle_omega(20.0), rel=1e-3)


def test_bad_cpg_input(tmp_path):
    with pytest.raises(CpgbenchError, match="position_gain"):
        CPGConfig(position_gain=-1.0)
    with pytest.raises(CpgbenchError, match="empty"):
        OptimizeConfig(omegas=())
    with pytest.raises(CpgbenchError, match="not found"):
        load_cpg(str(tmp_path / "nope.json"))
    bad = tmp_path / "cpg.json"
    bad.write_text(json.dumps({"env": "HalfCheetahBulletEnv-v0", "params": INITIAL_PARAMS, "config": {}}))
    with pytest.raises(CpgbenchError, match="HalfCheetah"):
        load_cpg(str(bad))
    with pytest.raises(CpgbenchError, match="no optimizer state"):
        optimize(OptimizeConfig(), str(tmp_path / "empty"), resume=True, progress=False)


@pytest.mark.slow
def test_small_serial_optimization_resumes_exactly(tmp_path):
    cfg = OptimizeConfig(omegas=(10.0, 25.0), reset_seeds=(0,), steps=60, popsize=4, generations=3)
    a = optimize(cfg, str(tmp_path / "a"), workers=0, executor_kind="serial", progress=False)
    from dataclasses import replace

    optimize(replace(cfg, generations=2), str(tmp_path / "b"), workers=0, executor_kind="serial", progress=False)
    b = optimize(cfg, str(tmp_path / "b"), workers=0, executor_kind="serial", resume=True, progress=False)
    assert a["params"] == b["params"] and a["best_fitness"] == b["best_fitness"]
    for f in ("cpg.json", "history.csv", "convergence.png", "es_state.npz"):
        assert (tmp_path / "a" / f).exists()
    ctrl = load_cpg(str(tmp_path / "a" / "cpg.json"))
    assert ctrl.params == a["params"]


def _shipped():
    return sorted(d for d in (os.listdir(ZOO) if os.path.isdir(ZOO) else []) if d.startswith("cpg-"))


@pytest.mark.sim
@pytest.mark.parametrize("name", _shipped())
def test_shipped_cpg_moves_forward_at_every_omega_and_does_what_its_stored_evaluation_says(name):
    """Forward at every trained omega, without a fall, and the same episodes as its eval/eval.csv (reset seed 0):
    progress and gait frequency; the Ant's trots step at their cycle frequency (the HalfCheetah's bound falls
    behind it above omega 15, which its stored evaluation and README say)."""
    ctrl = load_cpg(os.path.join(ZOO, name, "cpg.json"))
    stored = {r["omega"]: r for r in read_csv(os.path.join(ZOO, name, "eval", "eval.csv")) if r["seed"] == 0}
    recs = evaluate(ctrl, [10.0, 15.0, 20.0, 25.0], seeds=[0], steps=1000)
    for r in recs:
        assert not r["fell"], r["omega"]
        assert r["progress_return"] > 0, (r["omega"], r["progress_return"])
        s = stored[r["omega"]]
        assert r["progress_return"] == pytest.approx(s["progress_return"], rel=0.02), r["omega"]
        assert r["observed_omega"] == pytest.approx(s["observed_omega"], rel=0.02), r["omega"]
        if ctrl.env_id == "AntBulletEnv-v0":
            assert r["observed_omega"] == pytest.approx(r["cycle_omega"], rel=0.15), r["omega"]


def _progress_300(ctrl, wrap, omega=25.0, seed=0):
    env = make_env(ctrl.env_id, max_episode_steps=None, **ctrl.env_kwargs())
    if wrap:
        env = gymnasium.wrappers.ClipAction(env)
    obs, _ = env.reset(seed=seed)
    ctrl.reset(omega, seed)
    total, outside = 0.0, 0.0
    space = env.unwrapped.action_space
    for _ in range(300):
        a = ctrl.act(obs)
        outside = max(outside, float(np.max(np.maximum(space.low - a, a - space.high))))
        obs, _, term, _, info = env.step(a)
        total += info["progress"]
        if term:
            break
    env.close()
    return total, outside


@pytest.mark.sim
@pytest.mark.parametrize("name", _shipped())
def test_clip_action_changes_nothing_for_the_shipped_cpg(name):
    """The CPG's targets are radians, the units of the position-mode action space (the joint limits), and the
    env clips them to the limits itself: through ClipAction the episode is the same."""
    plain, outside = _progress_300(load_cpg(os.path.join(ZOO, name, "cpg.json")), wrap=False)
    clipped, _ = _progress_300(load_cpg(os.path.join(ZOO, name, "cpg.json")), wrap=True)
    assert clipped == plain and plain > 100
    if name == "cpg-thesis":
        assert outside > 0.1  # it asks for targets past the hip limits, which the env clips
