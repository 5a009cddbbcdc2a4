"""The CPG's gaits (baselines/cpg.py ``GAITS``): the Ant's trot, pace, bound and walk, one coupling through phase
offsets, s_i' = F(s_i) + c * sum_{j != i} (R(theta_i - theta_j) s_j - s_i); and the optimizer's two objectives,
the thesis's progress and the env's full reward."""

import json
import pickle

import numpy as np
import pytest
from clirun import run_script

from baselines.cpg import (
    ANT_GAIT_PHASES,
    DESIGNS,
    DT,
    FORMS,
    GAITS,
    TROT_INITIAL_PARAMS,
    CPGConfig,
    CPGController,
    _gait_step,
    _trot_step,
    cpg_derivative,
    cpg_design,
    gaits,
    load_cpg,
    trot_phases,
)
from baselines.optimize import OptimizeConfig, evaluate_population, per_omega_tables
from cpgbench.errors import CpgbenchError
from cpgbench.evaluator import evaluate
from cpgbench.oscillator import euler_cycle, vector_field
from cpgbench.zoo import cpg_gait

ANT = "AntBulletEnv-v0"
ANT_GAITS = ("trot", "pace", "bound", "walk")


def wrapped(a):
    return np.angle(np.exp(1j * np.asarray(a)))


def test_the_ant_has_four_gaits_on_the_trots_parameters_and_the_defaults_are_unchanged():
    assert gaits(ANT) == ANT_GAITS and gaits("HalfCheetahBulletEnv-v0") == ("bound",)
    assert DESIGNS[ANT] is GAITS[ANT, "trot"] is cpg_design(ANT) is cpg_design(ANT, "trot")
    assert DESIGNS["HalfCheetahBulletEnv-v0"] is GAITS["HalfCheetahBulletEnv-v0", "bound"]
    names = {g: GAITS[ANT, g].name for g in ANT_GAITS}
    assert names == {"trot": "cpg", "pace": "cpg-pace", "bound": "cpg-bound", "walk": "cpg-walk"}
    trot = GAITS[ANT, "trot"]
    for g in ANT_GAITS:
        d = GAITS[ANT, g]
        assert d.gait == g and d.phases == ANT_GAIT_PHASES[g]
        assert (d.param_bounds, d.initial_params, d.mapping, d.targets) == (
            trot.param_bounds, trot.initial_params, trot.mapping, trot.targets)
    # the trot as before: its own inlined step, the same start, K = +1 on a diagonal and -1 across
    assert trot.step is _trot_step
    assert trot.initial_unit_state == ((1.0, 0.0), (-1.0, 0.0), (1.0, 0.0), (-1.0, 0.0))
    k = np.array([[0, -1, 1, -1], [-1, 0, -1, 1], [1, -1, 0, -1], [-1, 1, -1, 0]], dtype=float)
    np.testing.assert_array_equal(trot.rotations, k[:, :, None, None] * np.eye(2))


def test_the_phases_in_action_order_are_the_documented_footfall_patterns():
    lf, lh, rh, rf = range(4)
    ph = ANT_GAIT_PHASES
    half, quarter = np.pi, np.pi / 2

    def apart(g, i, j):  # how far leg j runs behind leg i, in [0, 2 pi)
        return (ph[g][i] - ph[g][j]) % (2 * np.pi)

    assert apart("trot", lf, rh) == 0 and apart("trot", lh, rf) == 0 and apart("trot", lf, lh) == half
    assert apart("pace", lf, lh) == 0 and apart("pace", rh, rf) == 0 and apart("pace", lf, rf) == half
    assert apart("bound", lf, rf) == 0 and apart("bound", lh, rh) == 0 and apart("bound", lf, lh) == half
    order = [lh, lf, rh, rf]  # the lateral-sequence walk: each leg a quarter period after the previous one
    for a, b in zip(order, order[1:] + order[:1]):
        assert apart("walk", a, b) == pytest.approx(quarter)


@pytest.mark.parametrize("form", FORMS)
@pytest.mark.parametrize("key", list(GAITS))
def test_each_designs_fast_step_matches_the_documented_equations(key, form):
    env, gait = key
    cfg = CPGConfig(form=form, gait=gait)
    d = cpg_design(env, gait)
    s0 = np.random.default_rng(0).normal(size=(len(d.phases), 2)) * 2
    got = d.step(s0.copy(), 17.0, cfg)
    ref = s0
    for _ in range(cfg.substeps):
        ref = ref + DT / cfg.substeps * cpg_derivative(ref, 17.0, cfg, env)
    np.testing.assert_allclose(got, ref, atol=1e-12)


@pytest.mark.parametrize("form", FORMS)
def test_the_general_step_with_the_trots_phases_is_the_trots_step(form):
    cfg = CPGConfig(form=form)
    s = np.random.default_rng(3).normal(size=(4, 2)) * 2
    a, b = s.copy(), s.copy()
    for _ in range(50):
        a = _trot_step(a, 21.0, cfg)
        b = _gait_step(b, 21.0, cfg, ANT_GAIT_PHASES["trot"])
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)


@pytest.mark.parametrize("gait", ANT_GAITS)
def test_the_coupling_vanishes_on_the_gait_and_the_start_is_on_it(gait):
    cfg = CPGConfig(gait=gait)
    d = cpg_design(ANT, gait)
    rng = np.random.default_rng(2)
    for _ in range(3):
        base = rng.uniform(-np.pi, np.pi)
        r = rng.uniform(0.5, 3.0)
        s = r * np.column_stack([np.cos(base + np.array(d.phases)), np.sin(base + np.array(d.phases))])
        np.testing.assert_allclose(cpg_derivative(s, 15.0, cfg), vector_field(s, 15.0, r0=cfg.r0), atol=1e-12)
    c = CPGController(TROT_INITIAL_PARAMS, gait=gait)
    c.reset(15.0, 0)
    np.testing.assert_allclose(np.hypot(*c.state.T), cfg.r0)
    np.testing.assert_allclose(wrapped(trot_phases(c.state) - np.array(d.phases)), 0, atol=1e-15)
    np.testing.assert_allclose(cpg_derivative(c.state, 15.0, c.config), vector_field(c.state, 15.0), atol=1e-12)


@pytest.mark.parametrize("form", FORMS)
@pytest.mark.parametrize("gait", ANT_GAITS)
def test_each_gait_locks_to_its_phase_offsets_from_a_perturbed_start(gait, form):
    """Every leg's phase kicked by up to 1.2 rad and its radius scaled by 0.4..1.6: after 5 s at omega 15 the
    legs are back on the gait's relative phases and on the (Euler map's) limit cycle."""
    theta = np.array(ANT_GAIT_PHASES[gait])
    for seed in range(3):
        rng = np.random.default_rng(seed)
        c = CPGController(TROT_INITIAL_PARAMS, CPGConfig(form=form), gait=gait)
        c.reset(15.0, 0)
        kick = theta + rng.uniform(-1.2, 1.2, size=4)
        c.state = c.config.r0 * rng.uniform(0.4, 1.6, size=(4, 1)) * np.column_stack([np.cos(kick), np.sin(kick)])
        before = np.abs(wrapped(trot_phases(c.state) - trot_phases(c.state)[0] - (theta - theta[0])))
        for _ in range(int(5.0 / DT)):
            c.step_oscillators()
        ph = trot_phases(c.state)
        err = np.abs(wrapped((ph - ph[0]) - (theta - theta[0])))
        assert err.max() < 1e-3 and before.max() > 0.3, (seed, err, before)
        radius = euler_cycle(15.0, DT / c.config.substeps, r0=c.config.r0, form=form)[0]  # the Euler map's cycle
        np.testing.assert_allclose(np.hypot(*c.state.T), radius, rtol=0.01)


def test_the_gait_is_stored_in_the_config_and_checked_against_the_env():
    c = CPGController(TROT_INITIAL_PARAMS, gait="walk")
    assert c.gait == "walk" and c.config.gait == "walk" and c.design is GAITS[ANT, "walk"]
    assert c.describe()["config"]["gait"] == "walk"
    assert CPGController(TROT_INITIAL_PARAMS, CPGConfig(gait="pace")).gait == "pace"
    assert CPGController(TROT_INITIAL_PARAMS).gait == "trot" and CPGController(TROT_INITIAL_PARAMS).config.gait == ""
    c2 = pickle.loads(pickle.dumps(c))  # the process pool's copy steps the same
    c.reset(20.0, 0), c2.reset(20.0, 0)
    np.testing.assert_array_equal([c.act(None) for _ in range(20)], [c2.act(None) for _ in range(20)])
    with pytest.raises(CpgbenchError, match="no 'walk' gait is defined for HalfCheetahBulletEnv-v0; its gaits: bound"):
        CPGController({}, gait="walk", env_id="HalfCheetahBulletEnv-v0")
    with pytest.raises(CpgbenchError, match="unknown gait 'gallop'"):
        CPGConfig(gait="gallop")
    with pytest.raises(CpgbenchError, match="gait 'walk' given, but the CPG config's gait is 'pace'"):
        CPGController(TROT_INITIAL_PARAMS, CPGConfig(gait="pace"), gait="walk")
    with pytest.raises(CpgbenchError, match="its gaits: trot, pace, bound, walk"):
        cpg_design(ANT, "gallop")
    assert cpg_gait({"config": {"gait": "walk"}}) == "walk" and cpg_gait({"config": {}}) == "trot"


def test_a_cpg_json_without_a_gait_is_the_envs_default_and_one_with_one_loads_it(tmp_path):
    old = tmp_path / "old.json"
    old.write_text(json.dumps({"params": TROT_INITIAL_PARAMS, "config": {"form": "angular"}}))
    assert load_cpg(str(old)).gait == "trot" and load_cpg(str(old)).config == CPGConfig(form="angular")
    new = tmp_path / "new.json"
    new.write_text(json.dumps({"params": TROT_INITIAL_PARAMS, "config": CPGController(
        TROT_INITIAL_PARAMS, gait="bound").describe()["config"]}))
    assert load_cpg(str(new)).gait == "bound"


def test_the_objective_is_checked_and_an_old_config_reads_as_the_thesiss():
    with pytest.raises(CpgbenchError, match="unknown objective 'speed'; choose one of progress, reward"):
        OptimizeConfig(objective="speed")
    with pytest.raises(CpgbenchError, match="its gaits: bound"):
        OptimizeConfig(env_id="HalfCheetahBulletEnv-v0", cpg=CPGConfig(gait="trot"))
    d = OptimizeConfig().__dict__ | {"cpg": {"form": "thesis"}}
    d.pop("objective")
    cfg = OptimizeConfig.from_dict(d)
    assert cfg.objective == "progress" and cfg.cpg.gait == "" and cfg == OptimizeConfig()


class _FakeExecutor:
    """Records with made-up returns, so that the fitness arithmetic can be checked without a simulator."""

    def map(self, fn, tasks, progress=None):
        out = []
        for i, t in enumerate(tasks):
            p = t.omega * 10 + t.seed + i * 0.5
            out.append({"progress_return": p, "total_return": p - 3.0 * t.omega})
        return out


def test_the_fitness_follows_the_objective_and_the_progress_one_is_the_thesiss():
    X = np.full((3, 9), 0.5)
    base = dict(omegas=(10.0, 20.0), reset_seeds=(0, 1), popsize=3)
    F, P = evaluate_population(OptimizeConfig(**base), X, _FakeExecutor())
    recs = _FakeExecutor().map(None, [type("T", (), {"omega": w, "seed": s})() for _ in range(3)
                                      for w in (10.0, 20.0) for s in (0, 1)])
    prog = np.array([r["progress_return"] for r in recs]).reshape(3, 2, 2)
    rew = np.array([r["total_return"] for r in recs]).reshape(3, 2, 2)
    np.testing.assert_array_equal(P, prog.mean(axis=2))
    np.testing.assert_array_equal(F, prog.mean(axis=2).mean(axis=1))
    cfg = OptimizeConfig(**base, objective="reward")
    Fr, Pr = evaluate_population(cfg, X, _FakeExecutor())
    np.testing.assert_array_equal(Fr, rew.mean(axis=2).mean(axis=1))
    assert Pr.shape == (3, 2, 2)
    tables = per_omega_tables(cfg, Pr[1])
    np.testing.assert_array_equal(tables["per_omega_progress"], prog[1].mean(axis=1))
    np.testing.assert_array_equal(tables["per_omega_reward"], rew[1].mean(axis=1))
    assert list(per_omega_tables(OptimizeConfig(**base), P[1])) == ["per_omega_progress"]


def test_the_command_records_the_gait_and_objective_and_names_the_default_folder_after_them(tmp_path, monkeypatch):
    from cpgbench_scripts import optimize_cpg

    monkeypatch.chdir(tmp_path)
    ap = optimize_cpg.make_parser()
    cfg, out = optimize_cpg.build(ap.parse_args(["--gait", "walk", "--objective", "reward", "--oscillator",
                                                 "angular", "--workers", "0"]))
    assert (cfg.cpg.gait, cfg.objective, out) == ("walk", "reward", "runs/cpg-ant-walk-angular-reward-s1")
    head = optimize_cpg.header(cfg, out, ap.parse_args(["--workers", "0"])).splitlines()
    assert head[0].startswith("CMA-ES on the walk CPG, Eq. 2.1 in its angular form")
    assert "fitness: the mean reward return" in head[1]
    cfg, out = optimize_cpg.build(ap.parse_args(["--gait", "trot", "--workers", "0"]))  # the default, said
    assert (cfg.cpg.gait, cfg.objective, out) == ("", "progress", "runs/cpg-ant-thesis-s1")
    cfg, out = optimize_cpg.build(ap.parse_args(["--gait", "pace", "--out", "x/{gait}-{objective}", "--workers", "0"]))
    assert out == "x/pace-progress"
    with pytest.raises(CpgbenchError, match="no 'trot' gait is defined for HalfCheetahBulletEnv-v0; its gaits: bound"):
        optimize_cpg.build(ap.parse_args(["--env", "HalfCheetahBulletEnv-v0", "--gait", "trot"]))


@pytest.mark.sim
def test_a_tiny_walk_run_on_the_full_reward_writes_a_cpg_json_that_loads_back_and_resumes(tmp_path):
    out = tmp_path / "run"
    tiny = ["--gait", "walk", "--objective", "reward", "--popsize", "3", "--omegas", "15", "--reset-seeds", "0",
            "--steps", "40", "--workers", "0", "--out", str(out)]
    p = run_script("optimize_cpg", *tiny, "--generations", "1")
    assert p.returncode == 0, p.stderr[-2000:]
    assert p.stdout.startswith("CMA-ES on the walk CPG") and "per-omega reward 15.0: " in p.stdout
    p = run_script("optimize_cpg", *tiny, "--generations", "2", "--resume")
    assert p.returncode == 0, p.stderr[-2000:]
    res = json.loads((out / "cpg.json").read_text())
    assert res["name"] == "cpg-walk-thesis-reward"
    assert res["config"]["gait"] == "walk" and res["optimize"]["objective"] == "reward"
    assert json.loads((out / "config.json").read_text())["optimize"]["cpg"]["gait"] == "walk"
    assert set(res["per_omega_progress"]) == set(res["per_omega_reward"]) == {"15.0"}
    assert res["best_fitness"] == res["per_omega_reward"]["15.0"]
    assert OptimizeConfig.from_dict(res["optimize"]).objective == "reward"
    ctrl = load_cpg(str(out / "cpg.json"))
    assert ctrl.gait == "walk" and ctrl.config.gait == "walk" and ctrl.params == res["params"]
    rec = evaluate(ctrl, [15.0], seeds=[0], steps=40)[0]  # the same episode: its full reward is the fitness
    assert rec["total_return"] == pytest.approx(res["best_fitness"], abs=1e-9)
    assert rec["progress_return"] == pytest.approx(res["per_omega_progress"]["15.0"], abs=1e-9)
    assert len((out / "history.csv").read_text().splitlines()) == 3
