"""The HalfCheetah bound CPG (baselines/cpg.py): two Eq. 2.1 oscillators pulled towards anti-phase, mapped to
thigh / shin / foot targets, optimized by the same CMA-ES as the Ant's trot."""

import json
import os
import pickle
from dataclasses import replace

import numpy as np
import pytest
from clirun import run_script

from baselines.cpg import (
    BOUND_INITIAL_PARAMS,
    BOUND_PARAM_BOUNDS,
    DT,
    FORMS,
    CPGConfig,
    CPGController,
    cpg_derivative,
    cpg_design,
    load_cpg,
    params_from_unit,
    params_to_unit,
    trot_phases,
)
from baselines.optimize import OptimizeConfig, optimize
from cpgbench.envs import robot_spec
from cpgbench.errors import CpgbenchError
from cpgbench.evaluator import evaluate
from cpgbench.oscillator import euler_cycle, vector_field

ENV = "HalfCheetahBulletEnv-v0"
ZOO = os.path.join(os.path.dirname(__file__), "..", "zoo")


def cheetah(form="thesis", params=None, **cfg) -> CPGController:
    return CPGController(params or BOUND_INITIAL_PARAMS, CPGConfig(form=form, **cfg), env_id=ENV)


@pytest.mark.parametrize("form", FORMS)
def test_the_coupling_vanishes_on_the_bound(form):
    cfg = CPGConfig(form=form)
    rng = np.random.default_rng(1)
    for _ in range(5):
        b = rng.normal(size=2) * 2
        s = np.array([b, -b])  # the front leg half a period from the back leg
        np.testing.assert_allclose(cpg_derivative(s, 17.0, cfg, ENV), vector_field(s, 17.0, r0=cfg.r0, form=form),
                                   atol=1e-12)
    s = np.array([[2.4, 0.0], [2.4, 0.0]])  # in phase: the coupling pulls each towards minus the other
    assert not np.allclose(cpg_derivative(s, 17.0, cfg, ENV), vector_field(s, 17.0, r0=cfg.r0, form=form))


@pytest.mark.parametrize("form", FORMS)
def test_inlined_bound_step_matches_the_documented_equations(form):
    cfg = CPGConfig(form=form)
    c = cheetah(form)
    c.omega = 17.0
    s0 = np.random.default_rng(0).normal(size=(2, 2))
    c.state = s0.copy()
    c.step_oscillators()
    ref = s0
    for _ in range(cfg.substeps):
        ref = ref + DT / cfg.substeps * cpg_derivative(ref, 17.0, cfg, ENV)
    np.testing.assert_allclose(c.state, ref, atol=1e-12)


@pytest.mark.parametrize("seed", range(5))
def test_a_perturbed_state_is_pulled_back_to_anti_phase(seed):
    rng = np.random.default_rng(seed)
    c = cheetah()
    c.reset(10.0, 0)
    r0 = c.config.r0
    ph = rng.uniform(-np.pi, np.pi)
    kick = rng.choice([-1.0, 1.0]) * rng.uniform(0.5, 2.5)  # rad away from anti-phase
    c.state = np.array([[np.cos(ph), np.sin(ph)], [-np.cos(ph + kick), -np.sin(ph + kick)]]) * r0 * rng.uniform(
        0.3, 1.5, size=(2, 1))
    period_steps = int(2 * np.pi / c.cycle_omega(10.0) / DT)  # ~92 control steps
    errors = []
    for _ in range(3):
        for _ in range(period_steps):
            c.step_oscillators()
        p = trot_phases(c.state)
        errors.append(abs(np.angle(np.exp(1j * (p[1] - p[0] - np.pi)))))
    assert errors[-1] < 0.05 and errors[-1] < errors[0]
    np.testing.assert_allclose(np.hypot(*c.state.T), euler_cycle(10.0, DT / c.config.substeps)[0], rtol=0.02)


def test_the_action_is_the_documented_mapping_over_one_cycle():
    c = cheetah()
    c.reset(10.0, 0)
    assert c.env_id == ENV and c.design.gait == "bound"
    n = int(2 * np.pi / c.cycle_omega(10.0) / DT) + 1
    acts, states = [], []
    for _ in range(n):
        acts.append(c.act(np.zeros(26)))
        states.append(c.state.copy())
    acts, states = np.array(acts), np.array(states)
    assert acts.shape == (n, robot_spec(ENV).action_dim)
    p, r0 = c.params, c.config.r0
    for leg, (x, y) in zip(("back", "front"), states.transpose(1, 2, 0)):
        k = 0 if leg == "back" else 3
        v = (x * np.cos(p[f"phase_{leg}"]) + y * np.sin(p[f"phase_{leg}"])) / r0
        for j, (joint, drive) in enumerate((("thigh", x / r0), ("shin", v), ("foot", v))):
            want = p[f"{joint}_offset_{leg}"] + p[f"{joint}_amp_{leg}"] * drive
            np.testing.assert_allclose(acts[:, k + j], want, atol=1e-12)
            # over one cycle each target sweeps offset +- |amp| (on the Euler map's cycle, a hair outside r0)
            half = 0.5 * (acts[:, k + j].max() - acts[:, k + j].min())
            assert half == pytest.approx(abs(p[f"{joint}_amp_{leg}"]), rel=0.03)
            assert 0.5 * (acts[:, k + j].max() + acts[:, k + j].min()) == pytest.approx(
                p[f"{joint}_offset_{leg}"], abs=0.03)
    # the legs are half a period apart: the back thigh's cycle is the front thigh's, shifted by half a period
    u_back, u_front = states[:, 0, 0], states[:, 1, 0]
    np.testing.assert_allclose(u_back, -u_front, atol=1e-9)


def test_parameters_are_bounded_and_round_trip_through_the_unit_box():
    design = cpg_design(ENV)
    assert 12 <= len(design.param_names) <= 14 and set(BOUND_INITIAL_PARAMS) == set(BOUND_PARAM_BOUNDS)
    u = params_to_unit(BOUND_INITIAL_PARAMS, ENV)
    assert np.all((u > 0.05) & (u < 0.95))  # CMA-ES starts from the hand-set point itself, not a clipped one
    back = params_from_unit(u, ENV)
    assert all(back[k] == pytest.approx(v, abs=1e-12) for k, v in BOUND_INITIAL_PARAMS.items())
    assert params_from_unit(np.zeros(14), ENV) == {k: lo for k, (lo, _) in BOUND_PARAM_BOUNDS.items()}


def test_a_controller_survives_pickling_for_the_process_pool():
    c = cheetah("angular")
    c2 = pickle.loads(pickle.dumps(c))
    c.reset(20.0, 0), c2.reset(20.0, 0)
    np.testing.assert_array_equal([c.act(None) for _ in range(20)], [c2.act(None) for _ in range(20)])


def _write_cpg(path, env, params):
    path.write_text(json.dumps({"env": env, "params": params, "config": {}}))
    return str(path)


def test_a_cpg_of_one_env_loaded_for_the_other_is_a_one_line_error(tmp_path):
    hc = _write_cpg(tmp_path / "hc.json", ENV, BOUND_INITIAL_PARAMS)
    assert load_cpg(hc).env_id == ENV and load_cpg(hc, ENV).params == BOUND_INITIAL_PARAMS
    ant = os.path.join(ZOO, "cpg-thesis", "cpg.json")
    for path, env, other in ((hc, "AntBulletEnv-v0", ENV), (ant, ENV, "AntBulletEnv-v0")):
        with pytest.raises(CpgbenchError) as e:
            load_cpg(path, env)
        assert str(e.value) == f"{path} is a CPG for {other}, not for {env}"
    wrong = _write_cpg(tmp_path / "wrong.json", ENV, {"hip_amp_front": 0.3})  # an Ant's parameters
    with pytest.raises(CpgbenchError, match="HalfCheetahBulletEnv-v0 bound CPG parameters missing") as e:
        load_cpg(wrong)
    assert "\n" not in str(e.value)
    with pytest.raises(CpgbenchError, match="no CPG design"):
        load_cpg(_write_cpg(tmp_path / "x.json", "HopperBulletEnv-v0", {}))
    with pytest.raises(CpgbenchError, match="no CPG is defined for 'HopperBulletEnv-v0'"):
        OptimizeConfig(env_id="HopperBulletEnv-v0")


def test_the_command_names_the_robot_and_the_gait(tmp_path, monkeypatch):
    from cpgbench_scripts import optimize_cpg

    monkeypatch.chdir(tmp_path)  # build() checks the default folder, relative to here
    a = optimize_cpg.make_parser().parse_args(["--env", ENV, "--workers", "0"])
    cfg, out = optimize_cpg.build(a)
    assert cfg.env_id == ENV and out == os.path.join("runs", "cpg-halfcheetah-thesis-s1")
    head = optimize_cpg.header(cfg, out, a).splitlines()
    assert head[0].startswith("CMA-ES on the bound CPG, Eq. 2.1 in its thesis form")
    assert f"steps on {ENV}, serial" in head[1]
    (tmp_path / "runs" / "cpg-halfcheetah-angular-s2").mkdir(parents=True)
    (tmp_path / "runs" / "cpg-halfcheetah-angular-s2" / "history.csv").write_text("generation\n")
    p = run_script("optimize_cpg", "--env", ENV, "--oscillator", "angular", "--seed", "2", cwd=tmp_path)
    assert p.returncode == 2 and "cpg-halfcheetah-angular-s2 holds a run already" in p.stderr


@pytest.mark.sim
def test_a_real_bound_moves_forward_and_steps_at_its_cycle_frequency():
    """The hand-set parameters: forward, upright, and the feet land once per oscillator cycle at two omegas (over
    600 steps: at omega 10 the front foot chatters for the first ~400)."""
    recs = evaluate(cheetah(), [10.0, 20.0], seeds=[0], steps=600)
    for r in recs:
        assert r["progress_return"] > 50 and abs(r["net_turn"]) < 0.5, r  # forward, not flipped over
        assert r["observed_omega"] == pytest.approx(r["cycle_omega"], rel=0.15), r["omega"]
    assert recs[1]["observed_omega"] > 1.5 * recs[0]["observed_omega"]


@pytest.mark.slow
def test_a_tiny_cma_es_run_on_halfcheetah_writes_a_loadable_cpg_and_resumes_exactly(tmp_path):
    cfg = OptimizeConfig(env_id=ENV, omegas=(10.0,), reset_seeds=(0,), steps=50, popsize=3, generations=2)
    a = optimize(cfg, str(tmp_path / "a"), workers=0, executor_kind="serial", progress=False)
    optimize(replace(cfg, generations=1), str(tmp_path / "b"), workers=0, executor_kind="serial", progress=False)
    b = optimize(cfg, str(tmp_path / "b"), workers=0, executor_kind="serial", resume=True, progress=False)
    assert a["params"] == b["params"] and a["best_fitness"] == b["best_fitness"]
    saved = json.loads((tmp_path / "a" / "cpg.json").read_text())
    assert saved["env"] == ENV and saved["name"] == "cpg-halfcheetah-thesis"
    assert saved["param_order"] == list(BOUND_PARAM_BOUNDS)
    ctrl = load_cpg(str(tmp_path / "a" / "cpg.json"))
    assert ctrl.env_id == ENV and ctrl.params == a["params"] and ctrl.trained_omegas == (10.0,)
    with pytest.raises(CpgbenchError, match="env_id HalfCheetahBulletEnv-v0 there, AntBulletEnv-v0 here"):
        optimize(replace(cfg, env_id="AntBulletEnv-v0"), str(tmp_path / "a"), workers=0, executor_kind="serial",
                 resume=True, progress=False)
