import csv
import os

import numpy as np
import pytest
import torch

from cpgbench.errors import CpgbenchError
from cpgbench.evaluator import evaluate
from cpgbench.oscillator import euler_step
from learned.checkpoint import build_agent, load_checkpoint
from learned.config import TrainConfig, table_defaults
from learned.policy import LearnedController
from learned.trainer import intrinsic_weight, static_floor, train

TINY = dict(num_envs=2, n_steps=64, minibatches=4, epochs=2, workers=0, checkpoint_every=2)


@pytest.mark.parametrize("form", ["thesis", "angular"])
def test_model_vector_field_is_the_project_oscillator(form):
    cfg = TrainConfig(oscillator=form, **TINY, timesteps=1024)
    agent = build_agent(cfg)
    s = torch.randn(5, 28)
    w = torch.tensor([[10.0], [12.0], [15.0], [20.0], [25.0]])
    ref = np.stack([euler_step(s[i].numpy().astype(float), float(w[i]), 0.0165, form=form) for i in range(5)])
    np.testing.assert_allclose(agent.predict(s, w).numpy(), ref, rtol=1e-5, atol=1e-5)


def test_kl_matches_closed_form_and_is_masked_at_resets():
    cfg = TrainConfig(**TINY, timesteps=1024)
    agent = build_agent(cfg)
    obs, prev = torch.randn(3, 28), torch.randn(3, 28)
    w = torch.full((3, 1), 10.0)
    has_prev = torch.tensor([1.0, 1.0, 0.0])
    _, kl, _ = agent.neg_elbo(obs, prev, has_prev, w, sigma_o=0.3)
    mu, logstd = agent.encode(obs, w)
    s_hat = agent.predict(agent.encode(prev, w)[0], w)
    q = torch.distributions.Normal(mu, logstd.exp())
    p = torch.distributions.Normal(s_hat, torch.full_like(s_hat, 0.3))
    ref = torch.distributions.kl_divergence(q, p).sum(-1) * has_prev
    torch.testing.assert_close(kl, ref, rtol=1e-4, atol=1e-4)
    assert kl[2] == 0


def test_static_floor_is_the_penalty_of_a_static_state():
    cfg = TrainConfig(**TINY, timesteps=1024)
    s = np.full(28, 2.4 / np.sqrt(2))  # every pair on the limit cycle
    pred = euler_step(s, 10.0, 0.0165)
    d2 = ((s - pred) ** 2).sum()  # a state that does not move is off by the field's step
    assert d2 == pytest.approx(static_floor(cfg, np.array(10.0), 14, 0.0165), rel=1e-6)


def test_bad_configs():
    with pytest.raises(CpgbenchError, match="empty"):
        TrainConfig(omegas=())
    with pytest.raises(CpgbenchError, match="omega"):
        TrainConfig(omegas=(0.0,))
    with pytest.raises(CpgbenchError, match="variant"):
        TrainConfig(variant="gan")
    with pytest.raises(CpgbenchError, match="not found"):
        load_checkpoint("/nonexistent/checkpoint.pt")
    with pytest.raises(CpgbenchError, match="warmup"):
        TrainConfig(warmup_start=0.2, warmup_end=1.5)
    for bad in (-1.0, 3.5, float("nan")):
        with pytest.raises(CpgbenchError, match="target angle"):
            TrainConfig(target_angle=bad)
    for bad in (-6.0, 2.0, float("nan")):
        with pytest.raises(CpgbenchError, match="initial log std"):
            TrainConfig(init_log_std=bad)


def test_initial_log_std_sets_the_first_policy_and_only_it():
    from learned.checkpoint import build_agent
    torch.manual_seed(0)
    a = build_agent(TrainConfig(init_log_std=-1.0, recipe="clock", policy_input="obs-clock"))
    torch.manual_seed(0)
    b = build_agent(TrainConfig(recipe="clock", policy_input="obs-clock"))
    torch.testing.assert_close(a.log_std.detach(), torch.full((8,), -1.0))
    torch.testing.assert_close(b.log_std.detach(), torch.zeros(8))
    # every other weight is drawn identically: the option changes the initial std and nothing else
    sa, sb = a.state_dict(), b.state_dict()
    assert all(torch.equal(sa[k], sb[k]) for k in sa if k != "log_std")
    obs = torch.zeros(1, 28)
    dist = a.dist_from_input(a.input_from_mu(obs, torch.zeros(1, 28), torch.tensor([10.0]), torch.zeros(1, 28)))
    torch.testing.assert_close(dist.stddev, torch.full((1, 8), float(np.exp(-1.0))))


def test_recipe_defaults_keep_table_4_2_for_the_thesis_recipe():
    t = table_defaults("AntBulletEnv-v0", "cvae", "thesis")
    assert (t.timesteps, t.beta, t.lam, t.oscillator, t.recipe) == (3_000_000, 10.0, 0.007, "thesis", "thesis")
    c = table_defaults("AntBulletEnv-v0", "cvae", "clock")
    assert (c.timesteps, c.beta, c.lam, c.oscillator, c.recipe) == (3_000_000, 1.0, 0.007, "angular", "clock")
    v = table_defaults("HalfCheetahBulletEnv-v0", "vae", "clock", beta=2.0)  # an explicit option wins
    assert (v.timesteps, v.beta, v.lam) == (3_500_000, 2.0, 0.007)
    with pytest.raises(CpgbenchError, match="recipe"):
        table_defaults("AntBulletEnv-v0", "cvae", "magic")
    # the scripts' default recipe (clock) given to the MLP: plain PPO, which has no clock to run
    assert table_defaults("AntBulletEnv-v0", "mlp", "clock").recipe == "thesis"
    with pytest.raises(CpgbenchError, match="mlp variant has none"):
        TrainConfig(variant="mlp", recipe="clock")


def test_the_clock_fixed_preset_is_the_clock_recipe_with_the_fixed_arms_settings():
    """The scripts' default: recipe clock, 2e6 steps, the ramp over 0.3M-0.9M steps, the CVAE policy's encoding
    at the top trained omega; `clock` alone keeps its meaning (old commands and checkpoints)."""
    f = table_defaults("AntBulletEnv-v0", "cvae", "clock-fixed")
    c = table_defaults("AntBulletEnv-v0", "cvae", "clock")
    assert f.recipe == "clock" and (f.timesteps, f.warmup_start, f.warmup_end) == (2_000_000, 0.15, 0.45)
    assert f.warmup_start * f.timesteps == 300_000 and f.warmup_end * f.timesteps == 900_000
    assert f.policy_omega_fixed == 25.0 and c.policy_omega_fixed == 0.0
    assert (c.timesteps, c.warmup_start, c.warmup_end) == (3_000_000, 0.2, 0.6)
    assert {k for k in f.to_dict() if f.to_dict()[k] != c.to_dict()[k]} == {
        "timesteps", "warmup_start", "warmup_end", "policy_omega_fixed"}
    assert table_defaults("AntBulletEnv-v0", "cvae", "clock-fixed", omegas=(10.0, 15.0)).policy_omega_fixed == 15.0
    assert table_defaults("AntBulletEnv-v0", "cvae", "clock-fixed", omegas=(),
                          omega_range=(8.0, 20.0)).policy_omega_fixed == 20.0
    assert table_defaults("AntBulletEnv-v0", "cvae", "clock-fixed", policy_omega_fixed=0.0).policy_omega_fixed == 0
    # the VAE's encoder ignores omega, and the obs-clock input has no encoding: no fixed omega for either
    assert table_defaults("AntBulletEnv-v0", "vae", "clock-fixed").policy_omega_fixed == 0.0
    assert table_defaults("AntBulletEnv-v0", "cvae", "clock-fixed", policy_input="obs-clock").policy_omega_fixed == 0
    m = table_defaults("AntBulletEnv-v0", "mlp", "clock-fixed")
    assert (m.recipe, m.timesteps) == ("thesis", 3_000_000)
    with pytest.raises(CpgbenchError, match="unknown recipe"):
        TrainConfig(recipe="clock-fixed")  # a preset is the scripts' name; a config holds its recipe


def test_intrinsic_weight_ramp_and_its_ablation():
    ramp = TrainConfig(recipe="clock", warmup_start=0.2, warmup_end=0.6)
    assert [intrinsic_weight(ramp, p) for p in (0.0, 0.2, 0.4, 0.6, 0.9)] == pytest.approx([0, 0, 0.5, 1, 1])
    flat = TrainConfig(recipe="clock", warmup_start=0.0, warmup_end=0.0)  # --warmup 0 0: no ramp
    assert [intrinsic_weight(flat, p) for p in (0.0, 0.5)] == [1.0, 1.0]
    assert intrinsic_weight(TrainConfig(recipe="thesis"), 0.0) == 1.0


def test_a_longer_budget_at_a_resume_is_recorded_and_refused_where_the_ramp_would_jump():
    from learned.trainer import budget_change
    old = TrainConfig(recipe="clock", timesteps=2_000_000, warmup_start=0.15, warmup_end=0.45)
    new = TrainConfig(recipe="clock", timesteps=3_500_000, warmup_start=0.15, warmup_end=0.45)
    # at 2e6 the ramp has ended under both budgets (progress 1.0 and 0.57): the weight stays 1
    assert budget_change(old, new, 2_000_000) == {"timesteps": 2_000_000, "field": "timesteps",
                                                  "from": 2_000_000, "to": 3_500_000}
    # mid-ramp (0.6M: weight 0.5 of 2e6, 0.071 of 3.5e6) the weight would jump: refused
    with pytest.raises(CpgbenchError, match=r"ramp's weight \(0.500 -> 0.071\); resume with --timesteps 2000000"):
        budget_change(old, new, 600_000)
    # no ramp (the thesis), or an annealed rate (stretched, as documented): recorded
    assert budget_change(TrainConfig(), TrainConfig(timesteps=4_000_000), 1_000_000)["to"] == 4_000_000
    assert budget_change(TrainConfig(anneal_lr=True), TrainConfig(anneal_lr=True, timesteps=4_000_000),
                         1_000_000)["from"] == 3_000_000


def test_learning_rate_is_constant_or_decays_linearly_to_zero():
    from learned.trainer import learning_rate
    const, decay = TrainConfig(lr=1e-4), TrainConfig(lr=1e-4, anneal_lr=True)
    assert [learning_rate(const, i, 4) for i in range(4)] == [1e-4] * 4
    assert [learning_rate(decay, i, 4) for i in range(4)] == pytest.approx([1e-4, 7.5e-5, 5e-5, 2.5e-5])


def test_adaptive_beta_steps_toward_the_target_and_stays_in_bounds():
    from learned.trainer import adapt_beta
    fixed = TrainConfig(recipe="clock", beta=1.0)
    assert adapt_beta(fixed, 1.0, 0.5) == 1.0  # beta_target 0: a fixed beta
    cfg = TrainConfig(recipe="clock", beta=1.0, beta_target=0.05, beta_rate=0.1)
    assert adapt_beta(cfg, 1.0, 0.05) == pytest.approx(1.0)  # on target: unchanged
    assert adapt_beta(cfg, 1.0, 0.15) == pytest.approx(np.exp(0.2))  # 3x the target: log beta += 0.1 * 2
    assert adapt_beta(cfg, 1.0, 0.0) == pytest.approx(np.exp(-0.1))  # no error: log beta -= rate
    assert adapt_beta(cfg, 3.9, 10.0) == 4.0 and adapt_beta(cfg, 0.26, 0.0) == 0.25  # [beta / 4, 4 beta]
    assert adapt_beta(cfg, 1.3, float("nan")) == 1.3
    with pytest.raises(CpgbenchError, match="needs the clock recipe"):
        TrainConfig(recipe="warmup-floor", beta_target=0.05)
    with pytest.raises(CpgbenchError, match="beta target must be >= 0"):
        TrainConfig(recipe="clock", beta_target=-1.0)
    with pytest.raises(CpgbenchError, match="beta rate"):
        TrainConfig(recipe="clock", beta_target=0.05, beta_rate=0.0)


@pytest.mark.slow
def test_adaptive_beta_is_logged_used_checkpointed_and_resumed(tmp_path):
    import csv
    from dataclasses import replace

    from learned.trainer import adapt_beta
    # no ramp, so beta adapts from the first update
    cfg = TrainConfig(variant="cvae", recipe="clock", oscillator="angular", beta=1.0, beta_target=0.05,
                      beta_rate=0.02, warmup_start=0.0, warmup_end=0.0, timesteps=4 * 128, **TINY)
    train(cfg, str(tmp_path / "full"), progress=False)
    with open(tmp_path / "full" / "progress.csv") as f:
        rows = list(csv.DictReader(f))
    betas = [float(r["beta"]) for r in rows]
    errors = [float(r["tracking_error"]) for r in rows]
    intr = [float(r["intrinsic"]) for r in rows]
    assert betas[0] == 1.0 and all(e > 0 for e in errors)
    # each update's beta is the previous one adapted to that rollout's error
    assert betas[1:] == pytest.approx([adapt_beta(cfg, b, e) for b, e in zip(betas, errors)][:-1], rel=1e-9)
    assert len(set(betas)) == len(betas)
    # the intrinsic reward paid is -beta * error (no ramp): the adapted beta is the one used
    assert intr == pytest.approx([-b * e for b, e in zip(betas, errors)], rel=1e-6)
    ck = torch.load(tmp_path / "full" / "checkpoint.pt", weights_only=True)
    assert ck["beta"] == pytest.approx(adapt_beta(cfg, betas[-1], errors[-1])) and ck["config"]["beta_target"] == 0.05
    # a zoo copy keeps the adapted beta (provenance) and drops what only resuming needs
    from learned.checkpoint import export_checkpoint
    shipped = export_checkpoint(str(tmp_path / "full" / "checkpoint.pt"), str(tmp_path / "ship.pt"))
    assert shipped["beta"] == ck["beta"] and "optimizer" not in shipped
    assert torch.load(tmp_path / "ship.pt", weights_only=True)["beta"] == ck["beta"]
    # stopped after 2 updates and resumed: the same betas
    train(replace(cfg, timesteps=2 * 128), str(tmp_path / "half"), progress=False)
    train(cfg, str(tmp_path / "half"), resume=True, progress=False)
    with open(tmp_path / "half" / "progress.csv") as f:
        assert [float(r["beta"]) for r in csv.DictReader(f)] == pytest.approx(betas)


@pytest.mark.slow
def test_annealed_learning_rate_reaches_the_optimizer_and_the_log(tmp_path):
    import csv
    cfg = TrainConfig(variant="cvae", timesteps=4 * 128, anneal_lr=True, lr=2e-4, **TINY)
    train(cfg, str(tmp_path), progress=False)
    with open(tmp_path / "progress.csv") as f:
        logged = [float(r["lr"]) for r in csv.DictReader(f)]
    assert logged == pytest.approx([2e-4, 1.5e-4, 1e-4, 5e-5])
    ckpt = torch.load(tmp_path / "checkpoint.pt", weights_only=True)
    assert ckpt["optimizer"]["param_groups"][0]["lr"] == pytest.approx(5e-5)
    assert ckpt["config"]["anneal_lr"] is True


@pytest.mark.slow
def test_short_training_writes_checkpoint_that_loads_resumes_exactly_and_evaluates(tmp_path):
    cfg = TrainConfig(variant="cvae", timesteps=4 * 128, **TINY)
    full = tmp_path / "full"
    train(cfg, str(full), progress=False, keep_every=2)
    # the same run, stopped after 2 updates (one checkpoint) and resumed
    half = tmp_path / "half"
    from dataclasses import replace
    train(replace(cfg, timesteps=2 * 128), str(half), progress=False)
    train(cfg, str(half), resume=True, progress=False)
    a = torch.load(full / "checkpoint.pt", weights_only=True)
    b = torch.load(half / "checkpoint.pt", weights_only=True)
    for k in a["model"]:
        torch.testing.assert_close(a["model"][k], b["model"][k], rtol=0, atol=0)
    assert a["timesteps"] == b["timesteps"] == 512
    # --keep-every 2: a copy of the checkpoint at updates 2 and 4, the last one equal to checkpoint.pt
    kept = sorted(os.listdir(full / "checkpoints"))
    assert kept == ["step-000000256.pt", "step-000000512.pt"]
    k1, k2 = (torch.load(full / "checkpoints" / f, weights_only=True) for f in kept)
    assert (k1["timesteps"], k2["timesteps"]) == (256, 512)
    for k in a["model"]:
        torch.testing.assert_close(k2["model"][k], a["model"][k], rtol=0, atol=0)
    assert any(not torch.equal(k1["model"][k], a["model"][k]) for k in a["model"])
    assert not (half / "checkpoints").exists()  # off by default
    with pytest.raises(CpgbenchError, match="multiple of --checkpoint-every"):
        train(cfg, str(tmp_path / "bad"), progress=False, keep_every=3)
    # the resumed log is the uninterrupted one, rows written before the resume included (ints stay ints)
    timing = {"wall_s", "env_steps_per_s", "collect_s", "update_s"}
    ra, rb = (list(csv.DictReader(open(d / "progress.csv"))) for d in (full, half))
    assert [r["update"] for r in rb] == ["1", "2", "3", "4"]
    assert [{k: v for k, v in r.items() if k not in timing} for r in ra] == \
        [{k: v for k, v in r.items() if k not in timing} for r in rb]
    # provenance names the code that ran: the commit at start, once per resumed segment that ran other code
    pa, pb = a["provenance"], b["provenance"]
    assert pa["git_commits"] == [pa["git_commit"]] and pb["git_commits"] == [pb["git_commit"]]
    assert (full / "progress.csv").exists() and (full / "curve.png").exists()
    ctrl = LearnedController(str(full / "checkpoint.pt"))
    recs = evaluate(ctrl, [10.0, 17.5], seeds=[0], steps=50)
    assert len(recs) == 2 and all(np.isfinite(r["total_return"]) for r in recs)
    with pytest.raises(CpgbenchError, match="not HalfCheetah"):
        LearnedController(str(full / "checkpoint.pt"), env_id="HalfCheetahBulletEnv-v0")
    with pytest.raises(CpgbenchError, match="mlp"):
        LearnedController(str(full / "checkpoint.pt"), variant="mlp")


@pytest.mark.slow
def test_multiseed_training_summarizes_across_seeds(tmp_path):
    from cpgbench.executor import make_executor
    from learned.multiseed import train_seeds

    cfg = TrainConfig(variant="mlp", timesteps=128, num_envs=2, n_steps=64, minibatches=4, epochs=1, workers=0)
    with make_executor("serial") as ex:
        s = train_seeds(cfg, [0, 1], str(tmp_path), ex, eval_omegas=[10.0, 25.0], eval_steps=30, keep_every=10)
    assert [r["seed"] for r in s["per_seed"]] == [0, 1]
    assert os.listdir(tmp_path / "seed1" / "checkpoints") == ["step-000000128.pt"]  # the last one, kept
    assert (tmp_path / "seed0" / "checkpoint.pt").exists() and (tmp_path / "seeds_summary.json").exists()
    m, h = s["mean_ci95"]["eval_progress"]
    assert np.isfinite(m) and h >= 0


@pytest.mark.slow
@pytest.mark.parametrize("policy_input", ["state", "phase", "obs", "obs-clock"])
def test_clock_recipe_trains_and_its_controller_keeps_a_clock(tmp_path, policy_input):
    from learned.clock import advance, project_to_cycle

    c = project_to_cycle(np.array([[3.0, 4.0, 0.0, 0.0]]), 2.4)
    np.testing.assert_allclose(c, [[1.44, 1.92, 2.4, 0.0]])
    c2 = advance(c, np.array([25.0]), 0.0165, "angular", 2.4)
    assert np.hypot(c2[0, 0], c2[0, 1]) == pytest.approx(2.4, rel=0.01)
    cfg = TrainConfig(variant="cvae", recipe="clock", beta=1.0, timesteps=256, policy_input=policy_input, **TINY)
    train(cfg, str(tmp_path), progress=False)
    ctrl = LearnedController(str(tmp_path / "checkpoint.pt"))
    rec = evaluate(ctrl, [20.0], seeds=[0], steps=40)[0]
    assert np.isfinite(rec["total_return"]) and ctrl.clock is not None
    # the controller's first action, by hand: c_0 = the first encoding on the cycle, c_1 one clock step on
    obs = np.linspace(-1.0, 1.0, 28)
    ctrl.reset(20.0, 0)
    act = ctrl.act(obs)
    with torch.no_grad():
        o = torch.as_tensor(ctrl.norm.obs(obs[None]), dtype=torch.float32)
        mu, _ = ctrl.agent.encode(o, torch.tensor([[20.0]]))
        c0 = project_to_cycle(mu.numpy().astype(float), 2.4)
        c1 = torch.as_tensor(advance(c0, np.array([20.0]), 0.0165, cfg.oscillator, 2.4), dtype=torch.float32)
        first = {"state": [mu], "phase": [mu - torch.as_tensor(c0, dtype=torch.float32)], "obs": [o, mu],
                 "obs-clock": [o]}
        want = ctrl.agent.policy(torch.cat(first[policy_input] + [c1], -1))[0].numpy()
    np.testing.assert_allclose(act, np.clip(want, -1, 1), rtol=1e-5, atol=1e-6)


def _short_episodes_rollout(cfg: TrainConfig, out: str):
    """One rollout of a fresh trainer whose episodes are cut at 25 steps, so that several end within it."""
    from cpgbench.vector import BatchVectorEnv
    from learned.trainer import Trainer

    tr = Trainer(cfg, out, progress=False)
    tr.envs.close()
    tr.envs = BatchVectorEnv(cfg.env_id, cfg.num_envs, workers=0, max_episode_steps=25)
    tr._start_segment()
    ro, _ = tr.collect()
    tr.envs.close()
    return tr, ro


@pytest.mark.parametrize("recipe", ["thesis", "clock", "clock-phase", "clock-obs", "clock-obs-clock"])
def test_collect_reuses_encodings_exactly_across_episode_ends(tmp_path, recipe):
    """The rollout encodes each observation once and reuses it; every stored log-prob must equal the one
    recomputed from scratch (encode o_t at its own omega), including the first step of each new episode,
    where the observation and omega change (a short time limit forces several ends per rollout)."""
    from learned.clock import project_to_cycle

    recipe, _, inp = recipe.partition("-")
    cfg = TrainConfig(variant="cvae", recipe=recipe, beta=1.0, timesteps=270, oscillator="angular",
                      num_envs=3, n_steps=90, minibatches=2, epochs=1, workers=0, policy_input=inp or "state")
    tr, ro = _short_episodes_rollout(cfg, str(tmp_path))
    b = ro.flat()
    with torch.no_grad():
        cn, c = (b["clock_next"], b["clock"]) if recipe == "clock" else (None, None)
        dist, mu = tr.agent.dist(b["obs"], b["omega"], cn, c)
        logp = dist.log_prob(b["actions"]).sum(-1)
    torch.testing.assert_close(logp, b["logp"], rtol=1e-5, atol=1e-5)
    if recipe == "clock":  # every episode's clock starts on the cycle at its first encoding's phase
        for t in (25, 50, 75):
            np.testing.assert_allclose(ro.clock[t], project_to_cycle(mu.view(90, 3, -1)[t].numpy().astype(float),
                                                                     cfg.r0), rtol=1e-5, atol=1e-5)


@pytest.mark.slow
def test_policy_omega_jitter_conditions_only_the_policys_encoding(tmp_path):
    """With a policy omega jitter the policy is given q(s | o_t, omega + u), u drawn once per episode within
    [-J, J]; the stored log-probs are those of that input (not of the episode's omega), the episode's omegas are
    those drawn without a jitter, and the PPO update runs on it."""
    from learned.ppo import ppo_update

    def rollout(jitter, sub):
        cfg = TrainConfig(variant="cvae", recipe="clock", beta=1.0, timesteps=270, oscillator="thesis", num_envs=3,
                          n_steps=90, minibatches=2, epochs=1, workers=0, policy_omega_jitter=jitter)
        return _short_episodes_rollout(cfg, str(tmp_path / sub))

    tr, ro = rollout(7.5, "j")
    _, plain = rollout(0.0, "p")
    np.testing.assert_array_equal(ro.omega, plain.omega)
    assert plain.policy_omega is None
    u = (ro.policy_omega - ro.omega)[..., 0]
    assert np.all(np.abs(u) <= 7.5) and np.ptp(u[:25], axis=0).max() < 1e-5  # one draw per episode ...
    assert np.abs(u[25:50] - u[:25].mean(0)).min() > 1e-6  # ... and a fresh one at the next
    b = ro.flat()
    with torch.no_grad():
        mu_pi = tr.agent.encode(b["obs"], b["policy_omega"])[0]
        mu = tr.agent.encode(b["obs"], b["omega"])[0]
        for m, same in ((mu_pi, True), (mu, False)):
            logp = tr.agent.dist_from_mu(b["obs"], m, b["omega"], b["clock_next"], b["clock"]).log_prob(
                b["actions"]).sum(-1)
            assert torch.allclose(logp, b["logp"], rtol=1e-5, atol=1e-5) == same
    seen, encode = [], tr.agent.encode  # the update encodes at the jittered omegas too
    tr.agent.encode = lambda o, w: (seen.append(w.clone()), encode(o, w))[1]
    stats = ppo_update(tr.agent, tr.opt, ro, tr.cfg, tr.gen)
    assert np.isfinite(stats["policy_loss"])
    jittered = [w for w in seen if not torch.isin(w, b["omega"].unique()).all()]
    assert len(jittered) == tr.cfg.minibatches and torch.isin(torch.cat(jittered), b["policy_omega"]).all()
    for bad in (dict(variant="vae"), dict(policy_input="obs-clock"), dict(recipe="warmup-floor")):
        with pytest.raises(CpgbenchError, match="policy omega jitter needs the CVAE"):
            TrainConfig(**{"variant": "cvae", "recipe": "clock", "policy_omega_jitter": 5.0, **bad})
    with pytest.raises(CpgbenchError, match="must lie in"):
        TrainConfig(variant="cvae", recipe="clock", policy_omega_jitter=-1.0)


@pytest.mark.slow
def test_fixed_policy_omega_conditions_the_policys_encoding_everywhere(tmp_path):
    """With a fixed policy omega W the policy is given q(s | o_t, W) at every omega, in training (stored
    log-probs, the PPO update's re-encoding) and in the saved controller, whose s_t (the state the rotation bar
    measures) stays the encoding at the episode's own omega."""
    from learned.clock import project_to_cycle
    from learned.ppo import ppo_update

    cfg = TrainConfig(variant="cvae", recipe="clock", beta=1.0, timesteps=270, oscillator="thesis", num_envs=3,
                      n_steps=90, minibatches=2, epochs=1, workers=0, policy_omega_fixed=25.0)
    tr, ro = _short_episodes_rollout(cfg, str(tmp_path))
    assert np.all(ro.policy_omega == 25.0) and 10.0 in ro.omega and 25.0 in ro.omega
    b = ro.flat()
    with torch.no_grad():
        at_w = tr.agent.encode(b["obs"], b["policy_omega"])[0]
        own = tr.agent.encode(b["obs"], b["omega"])[0]
        for m, same in ((at_w, True), (own, False)):
            logp = tr.agent.dist_from_mu(b["obs"], m, b["omega"], b["clock_next"], b["clock"]).log_prob(
                b["actions"]).sum(-1)
            assert torch.allclose(logp, b["logp"], rtol=1e-5, atol=1e-5) == same
    seen, encode = [], tr.agent.encode
    tr.agent.encode = lambda o, w: (seen.append(w.clone()), encode(o, w))[1]
    assert np.isfinite(ppo_update(tr.agent, tr.opt, ro, tr.cfg, tr.gen)["policy_loss"])
    assert sum(bool((w == 25.0).all()) for w in seen) >= tr.cfg.minibatches
    tr.agent.encode = encode
    tr.save()
    ctrl = LearnedController(tr.ckpt_path)
    obs = np.random.default_rng(0).normal(size=tr.obs_dim)
    ctrl.reset(10.0, 0)
    a = ctrl.act(obs)
    with torch.no_grad():
        o = torch.as_tensor(ctrl.norm.obs(obs[None]), dtype=torch.float32)
        s10 = ctrl.agent.encode(o, torch.tensor([[10.0]]))[0]
        s25 = ctrl.agent.encode(o, torch.tensor([[25.0]]))[0]
        c = torch.as_tensor(project_to_cycle(s10.numpy().astype(float), cfg.r0), dtype=torch.float32)
        cn = torch.as_tensor(ctrl.clock, dtype=torch.float32)
        want = ctrl.agent.policy(ctrl.agent.input_from_mu(o, s25, torch.tensor([[10.0]]), cn, c))[0]
    np.testing.assert_allclose(a, np.clip(want.numpy(), -1, 1), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(ctrl.last_state, s10[0].numpy(), rtol=1e-6)
    with pytest.raises(CpgbenchError, match="fixed omega"):
        ctrl.condition_encoder_on(10.0)
    for bad in (dict(variant="vae"), dict(policy_input="obs-clock"), dict(policy_omega_jitter=5.0)):
        with pytest.raises(CpgbenchError, match="fixed policy omega|not both"):
            TrainConfig(**{"variant": "cvae", "recipe": "clock", "policy_omega_fixed": 25.0, **bad})
    with pytest.raises(CpgbenchError, match="fixed policy omega must be"):
        TrainConfig(variant="cvae", recipe="clock", policy_omega_fixed=-1.0)


def test_phase_policy_input_hides_the_clock_speed():
    """policy_input="phase" feeds (s_t - c_t, c_{t+1}): for the same encoded deviation and the same next clock
    phase, two omegas give the same input (the state input (s_t, c_{t+1}) tells them apart)."""
    from learned.checkpoint import build_agent
    from learned.clock import advance

    obs = torch.zeros(2, 28)
    w = torch.tensor([[10.0], [25.0]])
    nxt = np.tile(np.array([2.4, 0.0] * 14), (2, 1))
    clock = np.stack([advance(nxt[i:i + 1], np.array([-float(w[i])]), 0.0165, "angular", 2.4)[0] for i in range(2)])
    dev = 0.1 * torch.ones(2, 28)
    for inp, same in (("phase", True), ("state", False)):
        cfg = TrainConfig(variant="cvae", recipe="clock", oscillator="angular", beta=1.0, policy_input=inp)
        agent = build_agent(cfg)
        c, cn = torch.as_tensor(clock, dtype=torch.float32), torch.as_tensor(nxt, dtype=torch.float32)
        x = agent.input_from_mu(obs, c + dev, w, cn, c)
        assert torch.allclose(x[0], x[1], atol=1e-5) == same
    with pytest.raises(CpgbenchError, match="policy input 'phase' needs the clock recipe"):
        TrainConfig(variant="cvae", recipe="thesis", policy_input="phase")
    with pytest.raises(CpgbenchError, match="policy input 'obs' needs the clock recipe and a representation"):
        TrainConfig(variant="cvae", recipe="warmup-floor", policy_input="obs")
