import csv
import glob
import json
import math
import os
from dataclasses import replace

import numpy as np
import pytest
import torch

from cpgbench.errors import CpgbenchError
from cpgbench.evaluator import evaluate
from cpgbench.oscillator import euler_step
from cpgbench.robots import CONTROL_DT
from learned.checkpoint import build_agent, load_checkpoint
from learned.config import CONFIG_VERSION, TrainConfig, table_defaults
from learned.extensions import ClockDecodeConfig
from learned.policy import LearnedController
from learned.trainer import TIMING_COLUMNS, intrinsic_reward, intrinsic_weight, sample_omegas, train

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
TINY = dict(num_envs=2, n_steps=64, minibatches=4, epochs=2, workers=0, checkpoint_every=2)


@pytest.mark.parametrize("form", ["thesis", "angular"])
def test_model_vector_field_is_the_project_oscillator(form):
    cfg = TrainConfig(oscillator=form, **TINY, timesteps=1024)
    agent = build_agent(cfg)
    s = torch.randn(5, 28)
    w = torch.tensor([[10.0], [12.0], [15.0], [20.0], [25.0]])
    ref = np.stack([euler_step(s[i].numpy().astype(float), float(w[i]), CONTROL_DT, form=form) for i in range(5)])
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


def test_intrinsic_reward_of_each_recipe():
    d2 = np.array([0.0, 2.88, 5.76])
    thesis = TrainConfig(beta=10.0)
    r, err = intrinsic_reward(thesis, d2, 0.5, n_pairs=2)  # Eq. 3.5: no ramp, no normalization
    np.testing.assert_allclose(r, -10.0 * d2)
    assert err is None
    clock = TrainConfig(recipe="clock", beta=2.0, r0=1.2)  # e = d2 / (n_pairs r0^2), paid at the ramp's weight
    r, err = intrinsic_reward(clock, d2, 0.5, n_pairs=2)
    np.testing.assert_allclose(err, [0.0, 1.0, 2.0])
    np.testing.assert_allclose(r, [0.0, -1.0, -2.0])


def test_landed_obs_is_the_final_observation_where_an_episode_ended():
    from learned.normalize import Normalizer
    from learned.trainer import landed_obs

    norm = Normalizer(2, 3, 0.99)
    norm.obs(np.array([[1.0, 2.0], [3.0, 6.0]]), update=True)
    nxt = np.arange(6.0).reshape(3, 2)
    final = np.full((3, 2), 4.0)
    done = np.array([False, True, False])
    got = landed_obs(nxt, done, final, norm)
    np.testing.assert_array_equal(got[[0, 2]], nxt[[0, 2]])
    np.testing.assert_allclose(got[1], norm.obs(final[1:2])[0])
    assert np.array_equal(landed_obs(nxt, np.zeros(3, bool), None, norm), nxt)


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
    with pytest.raises(CpgbenchError, match="unknown recipe 'warmup-floor'"):
        TrainConfig(recipe="warmup-floor")
    with pytest.raises(CpgbenchError, match="config version 1"):
        TrainConfig(version=1)


def test_from_dict_round_trips_and_refuses_unknown_keys():
    cfg = table_defaults("AntBulletEnv-v0", "cvae", "clock-gain", omegas=(), omega_range=(8.0, 20.0))
    d = json.loads(json.dumps(cfg.to_dict()))  # as config.json stores it: lists, a nested mapping
    assert d["version"] == CONFIG_VERSION and d["clock_decode"] == {"coef": 1.0}
    assert TrainConfig.from_dict(d) == cfg
    assert TrainConfig.from_dict({"seed": 3}) == TrainConfig(seed=3)  # missing fields take their defaults
    with pytest.raises(CpgbenchError, match=r"^unknown config keys: bogus, policy_input$"):
        TrainConfig.from_dict({**d, "policy_input": "state", "bogus": 1})
    with pytest.raises(CpgbenchError, match="config version 3"):
        TrainConfig.from_dict({**d, "version": 3})
    with pytest.raises(CpgbenchError, match="^unknown clock_decode keys: form$"):
        TrainConfig.from_dict({**d, "clock_decode": {"coef": 1.0, "form": "gain"}})


V1_ONLY = {"intrinsic_norm": True, "policy_input": "state", "target_angle": 0.0, "init_log_std": 0.0,
           "anneal_lr": False, "beta_target": 0.0, "beta_rate": 0.05, "policy_omega_jitter": 0.0, "clock_decode": 0.0,
           "clock_decode_form": "penalty"}


def _v1(**fields) -> dict:
    """A version-1 config dict: no version key, and the fields version 2 removed (at their defaults unless
    ``fields`` sets them)."""
    d = TrainConfig(**{k: v for k, v in fields.items() if k not in V1_ONLY}).to_dict()
    del d["version"]
    d.update(V1_ONLY)
    d.update({k: v for k, v in fields.items() if k in V1_ONLY})
    return d


def test_migration_of_version_1_configs():
    assert TrainConfig.from_stored(_v1(seed=4)) == TrainConfig(seed=4)  # removed fields at their old defaults
    old = {k: v for k, v in _v1().items() if k not in ("clock_decode", "clock_decode_form", "beta_target")}
    assert TrainConfig.from_stored(old) == TrainConfig()  # older still: the fields were not there yet
    gain = _v1(recipe="clock", beta=1.0, clock_decode=1.0, clock_decode_form="gain")
    assert TrainConfig.from_stored(gain) == TrainConfig(recipe="clock", beta=1.0,
                                                        clock_decode=ClockDecodeConfig(coef=1.0))
    with pytest.raises(CpgbenchError, match="unknown config keys"):
        TrainConfig.from_dict(_v1())  # from_dict reads the current version only
    for fields, what in ((dict(policy_input="obs-clock"), "policy_input='obs-clock'"),
                         (dict(target_angle=0.785), "target_angle=0.785"),
                         (dict(anneal_lr=True), "anneal_lr=True"),
                         (dict(recipe="clock", beta=1.0, clock_decode=1.0), "'penalty' form"),
                         (dict(recipe="warmup-floor"), "recipe 'warmup-floor'")):
        d = _v1(**{k: v for k, v in fields.items() if k != "recipe"})
        d.update({k: v for k, v in fields.items() if k == "recipe"})
        with pytest.raises(CpgbenchError) as e:
            TrainConfig.from_stored(d)
        msg = str(e.value)
        assert what in msg and "removed" in msg and "git checkout 75155b6" in msg and "\n" not in msg


def test_a_checkpoint_with_a_removed_option_is_a_one_line_error(tmp_path):
    path = tmp_path / "old.pt"
    torch.save({"config": _v1(init_log_std=-2.0), "model": {}, "normalizer": {}}, path)
    with pytest.raises(CpgbenchError, match=r"old.pt: init_log_std=-2.0: this option was removed .*75155b6"):
        load_checkpoint(str(path))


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


def test_the_clock_fixed_preset_is_the_clock_recipe_with_the_default_procedures_settings():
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
    assert table_defaults("AntBulletEnv-v0", "vae", "clock-fixed").policy_omega_fixed == 0.0  # ignores omega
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
    assert budget_change(TrainConfig(), TrainConfig(timesteps=4_000_000), 1_000_000)["to"] == 4_000_000  # no ramp


# ---------------------------------------------------------------------------------------------- PPO by hand
def test_ppo_losses_are_the_clipped_surrogate_and_the_value_loss_by_hand():
    from learned.ppo import ppo_losses

    ratio = [1.0, 1.5, 0.5, 1.1]
    raw_adv = [1.0, -1.0, 2.0, 0.0]
    values, returns = [1.0, 2.0, 3.0, 4.0], [1.0, 0.0, 3.0, 6.0]
    t = lambda x: torch.tensor(x, dtype=torch.float64)  # noqa: E731
    pg, v_loss, r = ppo_losses(t([math.log(x) for x in ratio]), t([0.0] * 4), t(raw_adv), t(values), t(returns), 0.2)
    # advantages normalized over the minibatch: mean 0.5, (unbiased) std sqrt(5/3)
    std = math.sqrt(sum((a - 0.5) ** 2 for a in raw_adv) / 3)
    adv = [(a - 0.5) / (std + 1e-8) for a in raw_adv]
    # sample by sample: the clipped ratio is 1, 1.2, 0.8, 1.1; the pessimistic (smaller) term is taken
    assert adv[1] < 0 and adv[2] > 0
    terms = [1.0 * adv[0],          # inside the clip range
             1.5 * adv[1],          # ratio above 1.2 with A < 0: the unclipped term is the smaller, kept
             0.5 * adv[2],          # ratio below 0.8 with A > 0: the unclipped term is the smaller, kept
             1.1 * adv[3]]          # inside the clip range
    assert float(pg) == pytest.approx(-sum(terms) / 4, rel=1e-12)
    assert float(v_loss) == pytest.approx((0 + 4 + 0 + 4) / 4)
    np.testing.assert_allclose(r.numpy(), ratio)
    # where clipping binds (ratio 1.5 with A > 0, ratio 0.5 with A < 0) the clipped term is taken and has no gradient
    lp = t([math.log(1.5), math.log(0.5)]).requires_grad_()
    a2 = t([1.0, -1.0])
    pg2, _, _ = ppo_losses(lp, t([0.0, 0.0]), a2, t([0.0, 0.0]), t([0.0, 0.0]), 0.2)
    a_n = [1 / (math.sqrt(2) + 1e-8), -1 / (math.sqrt(2) + 1e-8)]
    assert float(pg2.detach()) == pytest.approx(-(1.2 * a_n[0] + 0.8 * a_n[1]) / 2, rel=1e-12)
    pg2.backward()
    assert lp.grad.abs().max() == 0


def test_ppo_update_takes_one_clipped_step_on_the_loss_by_hand():
    """One minibatch, one epoch, SGD with rate 1: the update's logged losses are :func:`ppo_losses` at the
    parameters before the step, and the step is minus the gradient of pg + vf_coef * v - ent_coef * H, scaled
    to max_grad_norm."""
    from learned.ppo import Rollout, ppo_losses, ppo_update

    cfg = TrainConfig(variant="mlp", num_envs=1, n_steps=6, minibatches=1, epochs=1, timesteps=6, vf_coef=0.5,
                      ent_coef=0.01, max_grad_norm=1e-3)
    torch.manual_seed(0)
    agent = build_agent(cfg)
    rng = np.random.default_rng(0)
    T, d, k = 6, 28, 8
    obs = rng.normal(size=(T, 1, d))
    actions = rng.normal(size=(T, 1, k))
    with torch.no_grad():
        dist = agent.dist(torch.as_tensor(obs[:, 0], dtype=torch.float32), torch.zeros(T, 1))[0]
        old_logp = dist.log_prob(torch.as_tensor(actions[:, 0], dtype=torch.float32)).sum(-1).numpy()
    old_logp = old_logp + rng.uniform(-0.5, 0.5, size=T)  # ratios on both sides of the clip range
    ro = Rollout(obs, np.zeros_like(obs), np.ones((T, 1)), np.full((T, 1, 1), 10.0), actions, old_logp[:, None],
                 np.zeros((T, 1)), rng.normal(size=(T, 1)), rng.normal(size=(T, 1)))
    b = ro.flat()
    before = [p.detach().clone() for p in agent.parameters()]
    dist = agent.dist(b["obs"], b["omega"])[0]
    pg, v, _ = ppo_losses(dist.log_prob(b["actions"]).sum(-1), b["logp"], b["advantages"],
                          agent.value(b["obs"], b["omega"]), b["returns"], cfg.clip)
    loss = pg + cfg.vf_coef * v - cfg.ent_coef * dist.entropy().sum(-1).mean()
    grads = torch.autograd.grad(loss, list(agent.parameters()))
    norm = torch.sqrt(sum((g**2).sum() for g in grads))
    assert norm > cfg.max_grad_norm  # the clip binds
    opt = torch.optim.SGD(agent.parameters(), lr=1.0)
    applied = []  # the gradient the optimizer steps on, after the clip
    opt.register_step_pre_hook(lambda *_: applied.append([p.grad.clone() for p in agent.parameters()]))
    stats = ppo_update(agent, opt, ro, cfg, torch.Generator().manual_seed(0))
    assert stats["policy_loss"] == pytest.approx(float(pg.detach()), rel=1e-5)
    assert stats["value_loss"] == pytest.approx(float(v.detach()), rel=1e-5)
    assert len(applied) == 1
    scale = cfg.max_grad_norm / (float(norm) + 1e-6)
    for p0, p, g, got in zip(before, agent.parameters(), grads, applied[0]):
        torch.testing.assert_close(got, scale * g, rtol=1e-4, atol=1e-10)
        torch.testing.assert_close(p.detach(), p0 - got)  # SGD at rate 1: minus that gradient


@pytest.mark.parametrize("variant,recipe", [("mlp", "thesis"), ("cvae", "clock-gain4"), ("cvae", "thesis")])
def test_ppo_update_equals_the_plain_minibatch_loop_bit_for_bit(variant, recipe):
    """The update's shortcuts (one shuffle per epoch then minibatch views, Normal without argument validation)
    change no number: it leaves exactly the weights and Adam state of the plain loop — each minibatch gathered from
    the flat rollout by its indices, the policy's Normal validated, each group clipped by
    ``torch.nn.utils.clip_grad_norm_``."""
    from torch.distributions import Normal

    from learned.extensions import make_extensions
    from learned.ppo import STAT_KEYS, Rollout, _minibatch_loss, clip_groups, ppo_update
    from learned.trainer import make_optimizer

    cfg = table_defaults("AntBulletEnv-v0", variant, recipe=recipe, num_envs=2, n_steps=32, minibatches=4, epochs=2)
    T, N, d = cfg.n_steps, cfg.num_envs, 28
    rng = np.random.default_rng(3)
    obs = rng.normal(size=(T, N, d))
    clock = rng.normal(size=(T, N, d)) if cfg.recipe == "clock" else None
    ro = Rollout(obs, np.roll(obs, 1, 0), (rng.uniform(size=(T, N)) > 0.1).astype(float),
                 rng.choice(np.array(cfg.omegas), size=(T, N, 1)), rng.normal(size=(T, N, 8)),
                 rng.normal(-8, 1, size=(T, N)), rng.normal(size=(T, N)), rng.normal(size=(T, N)),
                 rng.normal(size=(T, N)), clock, None if clock is None else np.roll(clock, -1, 0))

    def fresh():
        torch.manual_seed(0)
        exts = make_extensions(cfg)
        agent = build_agent(cfg, exts)
        return agent, make_optimizer(agent, cfg.lr), exts

    agent, opt, exts = fresh()
    torch.manual_seed(1)
    ppo_update(agent, opt, ro, cfg, torch.Generator().manual_seed(0), exts)

    ref, ref_opt, ref_exts = fresh()
    validated = ref.dist_from_input
    ref.dist_from_input = lambda x: Normal(validated(x).loc, validated(x).scale, validate_args=True)
    torch.manual_seed(1)
    b, gen, stats = ro.flat(), torch.Generator().manual_seed(0), dict.fromkeys(STAT_KEYS, 0.0)
    n = b["obs"].shape[0]
    mb = n // cfg.minibatches
    for _ in range(cfg.epochs):
        perm = torch.randperm(n, generator=gen)
        for i in range(cfg.minibatches):
            idx = perm[i * mb:(i + 1) * mb]
            loss, _, _ = _minibatch_loss(ref, {k: v[idx] for k, v in b.items()}, cfg, ref_exts, stats)
            ref_opt.zero_grad(set_to_none=True)
            loss.backward()
            for params in clip_groups(ref, ref_exts):
                torch.nn.utils.clip_grad_norm_(params, cfg.max_grad_norm)
            ref_opt.step()
    for (name, p), q in zip(agent.named_parameters(), ref.parameters()):
        assert torch.equal(p, q), name
    for s1, s2 in zip(opt.state_dict()["state"].values(), ref_opt.state_dict()["state"].values()):
        assert all(torch.equal(s1[k], s2[k]) for k in s1)


@pytest.mark.sim
def test_workers_change_no_number(tmp_path):
    """--workers 0 and --workers 2 train the same weights: the envs give the same numbers in either process
    (tests/test_vector.py) and the update runs on one thread either way."""
    import hashlib

    digests = []
    for workers in (0, 2):
        cfg = table_defaults("AntBulletEnv-v0", "cvae", recipe="clock-gain4", timesteps=512, num_envs=4, n_steps=64,
                             minibatches=2, epochs=2, workers=workers)
        train(cfg, str(tmp_path / f"w{workers}"), progress=False)
        ck = torch.load(tmp_path / f"w{workers}" / "checkpoint.pt", weights_only=True)
        h = hashlib.sha256()
        for _, v in sorted(ck["model"].items()):
            h.update(v.numpy().tobytes())
        digests.append(h.hexdigest())
    assert digests[0] == digests[1]


def test_observation_and_reward_normalizers_match_numpy_over_the_same_batches():
    from learned.normalize import Normalizer

    rng = np.random.default_rng(1)
    norm = Normalizer(3, 2, gamma=0.9)
    batches = [rng.normal(loc=[1.0, -2.0, 5.0], scale=[1.0, 0.5, 3.0], size=(n, 3)) for n in (5, 9, 1, 30)]
    for x in batches:
        norm.obs(x, update=True)
    seen = np.concatenate(batches)
    np.testing.assert_allclose(norm.obs_rms.mean, seen.mean(0), rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(norm.obs_rms.var, seen.var(0), rtol=1e-4)
    o = rng.normal(size=(4, 3)) * 100
    want = np.clip((o - seen.mean(0)) / np.sqrt(seen.var(0) + 1e-8), -10, 10)
    np.testing.assert_allclose(norm.obs(o), want, rtol=1e-4, atol=1e-4)
    assert norm.obs_rms.count == pytest.approx(len(seen) + 1e-4)  # normalizing without update leaves it
    # rewards: divided by the std of the discounted return, which restarts where an episode ended
    rewards = rng.normal(size=(20, 2)) + 1.0
    dones = np.zeros((20, 2), bool)
    dones[7, 0] = dones[12, 1] = True
    ret, returns, out = np.zeros(2), [], []
    for r, dn in zip(rewards, dones):
        ret = 0.9 * ret + r
        returns.append(ret.copy())
        out.append(norm.reward(r, dn))
        ret[dn] = 0.0
    returns = np.concatenate(returns)
    np.testing.assert_allclose(norm.ret_rms.var, returns.var(), rtol=1e-3)
    np.testing.assert_allclose(out[-1], np.clip(rewards[-1] / np.sqrt(returns.var() + 1e-8), -10, 10), rtol=1e-3)


# ---------------------------------------------------------------------------------------------- shipped zoo
LEARNED_ENTRIES = sorted(os.path.dirname(p) for p in glob.glob(os.path.join(ROOT, "zoo", "*", "checkpoint.pt")))


@pytest.mark.parametrize("entry", LEARNED_ENTRIES, ids=[os.path.basename(p) for p in LEARNED_ENTRIES])
def test_each_shipped_learned_checkpoint_loads_safely_in_the_current_format(entry, monkeypatch):
    import learned.checkpoint as lc

    path = os.path.join(entry, "checkpoint.pt")
    calls = []
    real = torch.load
    monkeypatch.setattr(lc.torch, "load", lambda *a, **k: (calls.append(k), real(*a, **k))[1])
    ck = load_checkpoint(path)
    assert calls and all(k.get("weights_only") is True for k in calls)
    monkeypatch.undo()
    raw = torch.load(path, weights_only=True)
    assert raw["config"]["version"] == CONFIG_VERSION and "optimizer" not in raw
    assert TrainConfig.from_dict(raw["config"]) == ck["config_obj"]
    assert json.load(open(os.path.join(entry, "config.json"))) == json.loads(json.dumps(raw["config"]))
    assert not os.path.isabs(raw["exported_from"])
    for name in ("checkpoint.pt", "config.json", "provenance.json"):
        data = open(os.path.join(entry, name), "rb").read()
        for prefix in (b"/work", b"/root", b"/tmp", b"/home"):
            assert prefix not in data, (name, prefix)
    build_agent(ck["config_obj"]).load_state_dict(ck["model"])  # strict: every weight has its place


# ---------------------------------------------------------------------------------------------- training
@pytest.mark.slow
def test_short_training_writes_checkpoint_that_loads_resumes_exactly_and_evaluates(tmp_path):
    cfg = TrainConfig(variant="cvae", timesteps=4 * 128, **TINY)
    full = tmp_path / "full"
    train(cfg, str(full), progress=False, keep_every=2)
    # the same run, stopped after 2 updates (one checkpoint) and resumed
    half = tmp_path / "half"
    train(replace(cfg, timesteps=2 * 128), str(half), progress=False)
    train(cfg, str(half), resume=True, progress=False)
    a = torch.load(full / "checkpoint.pt", weights_only=True)
    b = torch.load(half / "checkpoint.pt", weights_only=True)
    for k in a["model"]:
        torch.testing.assert_close(a["model"][k], b["model"][k], rtol=0, atol=0)
    assert a["timesteps"] == b["timesteps"] == 512
    assert b["config_changes"] == [{"timesteps": 256, "field": "timesteps", "from": 256, "to": 512}]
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
    with pytest.raises(CpgbenchError, match=r"different settings \(lr\)"):
        train(replace(cfg, lr=1e-3), str(half), resume=True, progress=False)
    # the resumed log is the uninterrupted one, rows written before the resume included (ints stay ints)
    ra, rb = (list(csv.DictReader(open(d / "progress.csv"))) for d in (full, half))
    assert [r["update"] for r in rb] == ["1", "2", "3", "4"]
    assert [{k: v for k, v in r.items() if k not in TIMING_COLUMNS} for r in ra] == \
        [{k: v for k, v in r.items() if k not in TIMING_COLUMNS} for r in rb]
    # provenance names the code that ran: the commit at start, once per resumed segment that ran other code
    pa, pb = a["provenance"], b["provenance"]
    assert pa["git_commits"] == [pa["git_commit"]] and pb["git_commits"] == [pb["git_commit"]]
    assert (full / "progress.csv").exists() and (full / "curve.png").exists()
    # a zoo copy drops what only resuming needs and names its source relative to the repository
    from learned.checkpoint import export_checkpoint
    shipped = export_checkpoint(str(full / "checkpoint.pt"), str(tmp_path / "ship.pt"))
    assert "optimizer" not in shipped and "torch_rng" not in shipped and not os.path.isabs(shipped["exported_from"])
    assert str(tmp_path).encode() not in open(tmp_path / "ship.pt", "rb").read()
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
def test_clock_recipe_trains_and_its_controller_keeps_a_clock(tmp_path):
    from learned.clock import advance, project_to_cycle

    c = project_to_cycle(np.array([[3.0, 4.0, 0.0, 0.0]]), 2.4)
    np.testing.assert_allclose(c, [[1.44, 1.92, 2.4, 0.0]])
    c2 = advance(c, np.array([25.0]), CONTROL_DT, "angular", 2.4)
    assert np.hypot(c2[0, 0], c2[0, 1]) == pytest.approx(2.4, rel=0.01)
    cfg = TrainConfig(variant="cvae", recipe="clock", beta=1.0, timesteps=256, **TINY)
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
        c1 = torch.as_tensor(advance(c0, np.array([20.0]), CONTROL_DT, cfg.oscillator, 2.4), dtype=torch.float32)
        want = ctrl.agent.policy(torch.cat([mu, c1], -1))[0].numpy()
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


@pytest.mark.parametrize("recipe", ["thesis", "clock", "clock-fixed"])
def test_collect_reuses_encodings_exactly_across_episode_ends(tmp_path, recipe):
    """The rollout encodes each observation once and reuses it; every stored log-prob must equal the one
    recomputed from scratch (encode o_t at its own omega), including the first step of each new episode,
    where the observation and omega change (a short time limit forces several ends per rollout)."""
    from learned.clock import project_to_cycle

    recipe, _, fixed = recipe.partition("-")
    cfg = TrainConfig(variant="cvae", recipe=recipe, beta=1.0, timesteps=270, oscillator="angular",
                      num_envs=3, n_steps=90, minibatches=2, epochs=1, workers=0,
                      policy_omega_fixed=25.0 if fixed else 0.0)
    tr, ro = _short_episodes_rollout(cfg, str(tmp_path))
    b = ro.flat()
    with torch.no_grad():
        dist, mu = tr.agent.dist(b["obs"], b["omega"], b["clock_next"] if recipe == "clock" else None)
        logp = dist.log_prob(b["actions"]).sum(-1)
    torch.testing.assert_close(logp, b["logp"], rtol=1e-5, atol=1e-5)
    if recipe == "clock":  # every episode's clock starts on the cycle at its first encoding's phase
        for t in (25, 50, 75):
            np.testing.assert_allclose(ro.clock[t], project_to_cycle(mu.view(90, 3, -1)[t].numpy().astype(float),
                                                                     cfg.r0), rtol=1e-5, atol=1e-5)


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
    assert 10.0 in ro.omega and 25.0 in ro.omega
    b = ro.flat()
    with torch.no_grad():
        at_w = tr.agent.encode(b["obs"], torch.full_like(b["omega"], 25.0))[0]
        own = tr.agent.encode(b["obs"], b["omega"])[0]
        for m, same in ((at_w, True), (own, False)):
            logp = tr.agent.dist_from_mu(b["obs"], m, b["omega"], b["clock_next"]).log_prob(b["actions"]).sum(-1)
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
        cn = torch.as_tensor(ctrl.clock, dtype=torch.float32)
        want = ctrl.agent.policy(torch.cat([s25, cn], -1))[0]
    np.testing.assert_allclose(a, np.clip(want.numpy(), -1, 1), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(ctrl.last_state, s10[0].numpy(), rtol=1e-6)
    assert project_to_cycle(s10.numpy().astype(float), cfg.r0).shape == ctrl.clock.shape
    with pytest.raises(CpgbenchError, match="fixed omega"):
        ctrl.condition_encoder_on(10.0)
    for bad in (dict(variant="vae"), dict(recipe="thesis")):
        with pytest.raises(CpgbenchError, match="fixed policy omega needs"):
            TrainConfig(**{"variant": "cvae", "recipe": "clock", "policy_omega_fixed": 25.0, **bad})
    with pytest.raises(CpgbenchError, match="fixed policy omega must be"):
        TrainConfig(variant="cvae", recipe="clock", policy_omega_fixed=-1.0)


# Tiny runs' final weights (sha256 of the state dict, first 16 hex digits), recorded with the code before the
# trainer was reorganized (commit 75155b6): the kept recipes and presets train bit for bit as they did.  Float
# results depend on the torch build, so the check runs only on the one they were recorded with.
RECORDED_TORCH = "2.13.0+cpu"
RECORDED_WEIGHTS = {"thesis": "b6526c50ce479800", "clock-fixed": "1084be3fcb8b5784", "clock-gain": "0b9e2232c11f0dfb"}


@pytest.mark.slow
@pytest.mark.skipif(torch.__version__ != RECORDED_TORCH, reason=f"weights recorded with torch {RECORDED_TORCH}")
@pytest.mark.parametrize("recipe", sorted(RECORDED_WEIGHTS))
def test_tiny_runs_train_the_recorded_weights(tmp_path, recipe):
    import hashlib

    cfg = table_defaults("AntBulletEnv-v0", "cvae", recipe, **TINY, timesteps=4 * 128)
    train(cfg, str(tmp_path), progress=False)
    h = hashlib.sha256()
    for k, v in torch.load(tmp_path / "checkpoint.pt", weights_only=True)["model"].items():
        h.update(k.encode())
        h.update(v.contiguous().numpy().tobytes())
    assert h.hexdigest()[:16] == RECORDED_WEIGHTS[recipe]


def test_train_learned_flags_have_help_with_defaults_and_reach_every_ppo_setting():
    from cpgbench_scripts import train_learned as tl

    ap = tl.make_parser()
    actions = [a for a in ap._actions if a.dest != "help"]
    assert all(a.help for a in actions)
    text = ap.format_help().lower()
    assert "session" not in text and "issue" not in text
    flags = {a.dest for a in actions}
    table_4_1 = {"minibatches", "epochs", "clip", "gae_lambda", "gamma", "vf_coef", "ent_coef", "max_grad_norm",
                 "hidden", "value_hidden", "r0", "lr", "num_envs", "n_steps"}
    assert table_4_1 <= flags
    assert "(default: 0.95)" in " ".join(ap.format_help().split())  # --gae-lambda
    cfg = tl.config_from_args(ap.parse_args(["--recipe", "clock-gain", "--gae-lambda", "0.9", "--hidden", "64",
                                             "--clock-decode", "0.5", "--seed", "3"]))
    assert cfg == table_defaults("AntBulletEnv-v0", "cvae", "clock-gain", gae_lambda=0.9, hidden=64, seed=3,
                                 clock_decode=ClockDecodeConfig(coef=0.5))
    assert tl.config_from_args(ap.parse_args([])) == table_defaults("AntBulletEnv-v0", "cvae", "clock-gain4")


def test_a_fresh_run_never_replaces_another(tmp_path):
    """Without --resume a non-empty output folder is a one-line error, and nothing in it changes."""
    from learned.trainer import check_fresh_out

    check_fresh_out(str(tmp_path / "new"), resume=False)  # a new folder is fine
    check_fresh_out(str(tmp_path), resume=False)  # so is an empty one
    (tmp_path / "checkpoint.pt").write_bytes(b"another run")
    with pytest.raises(CpgbenchError, match="holds a run already: continue it with --resume"):
        check_fresh_out(str(tmp_path), resume=False)
    check_fresh_out(str(tmp_path), resume=True)
    assert (tmp_path / "checkpoint.pt").read_bytes() == b"another run"
    with pytest.raises(CpgbenchError, match="is a file"):
        check_fresh_out(str(tmp_path / "checkpoint.pt"), resume=True)


@pytest.mark.sim
def test_a_dead_env_worker_costs_a_restart_from_the_last_checkpoint_not_the_run(tmp_path, monkeypatch, capsys):
    from cpgbench import vector
    from learned.trainer import Trainer

    monkeypatch.setattr(vector, "_cores_taken", lambda: 0.0)  # step on the workers, as on an idle machine
    monkeypatch.setattr(vector._Timing, "choose", lambda self, parallel_now, share: True)
    cfg = TrainConfig(variant="mlp", timesteps=4 * 128, **{**TINY, "workers": 2})
    train(cfg, str(tmp_path / "whole"), progress=False)
    update, killed = Trainer._update, []

    def dying(self, t_run):
        if self.update_i == 3 and not killed:  # after the checkpoint at update 2
            killed.append(self.envs._procs[0].pid)
            self.envs._procs[0].kill()
            self.envs._procs[0].join()
        return update(self, t_run)

    monkeypatch.setattr(Trainer, "_update", dying)
    train(cfg, str(tmp_path / "hit"), progress=False)
    assert killed and "continuing from the last checkpoint with new workers (restart 1 of 3)" in capsys.readouterr().err
    a, b = (torch.load(tmp_path / d / "checkpoint.pt", weights_only=True) for d in ("whole", "hit"))
    assert a["timesteps"] == b["timesteps"] == 512
    for k in a["model"]:
        torch.testing.assert_close(a["model"][k], b["model"][k], rtol=0, atol=0)


def test_a_damaged_checkpoint_falls_back_on_the_one_before_it(tmp_path, capsys):
    cfg = TrainConfig(variant="mlp", timesteps=4 * 128, **TINY)
    train(cfg, str(tmp_path / "whole"), progress=False)
    hit = tmp_path / "hit"
    train(replace(cfg, timesteps=3 * 128), str(hit), progress=False)  # checkpoints at updates 2 and 3
    assert torch.load(hit / "checkpoint.prev.pt", weights_only=True)["update"] == 2
    ck = hit / "checkpoint.pt"
    ck.write_bytes(ck.read_bytes()[:2000])  # cut short, as by a full disk
    train(cfg, str(hit), resume=True, progress=False)
    assert "resuming from the checkpoint before it" in capsys.readouterr().err
    a, b = (torch.load(tmp_path / d / "checkpoint.pt", weights_only=True) for d in ("whole", "hit"))
    for k in a["model"]:
        torch.testing.assert_close(a["model"][k], b["model"][k], rtol=0, atol=0)
    assert [r["update"] for r in csv.DictReader(open(hit / "progress.csv"))] == ["1", "2", "3", "4"]


def test_a_repeated_omega_is_drawn_as_often_as_it_is_listed():
    """--omegas is a multiset: each episode draws one entry uniformly, so 25 listed twice of three is drawn 2/3 of
    the time (a binomial 4-sigma band over 30,000 draws), and the support is the listed values only."""
    cfg = TrainConfig(omegas=(10.0, 25.0, 25.0))
    draws = sample_omegas(cfg, np.random.default_rng(0), 30_000)
    assert set(np.unique(draws)) == {10.0, 25.0}
    sd = math.sqrt(30_000 * (2 / 3) * (1 / 3))
    assert abs(int((draws == 25.0).sum()) - 20_000) < 4 * sd
    assert cfg.omega_bounds == (10.0, 25.0)


def test_first_omegas_are_drawn_until_their_fraction_then_p_omega():
    """The curriculum draws only the first omegas before its fraction of the run and only p(omega) from it on."""
    cfg = TrainConfig(omegas=(10.0, 15.0, 20.0, 25.0), first_omegas=(20.0, 25.0), first_omegas_until=0.45)
    rng = np.random.default_rng(0)
    assert set(np.unique(sample_omegas(cfg, rng, 2_000, progress=0.0))) == {20.0, 25.0}
    assert set(np.unique(sample_omegas(cfg, rng, 2_000, progress=0.4499))) == {20.0, 25.0}
    assert set(np.unique(sample_omegas(cfg, rng, 2_000, progress=0.45))) == {10.0, 15.0, 20.0, 25.0}
    ranged = TrainConfig(omegas=(), omega_range=(10.0, 25.0), first_omegas=(25.0,), first_omegas_until=1.0)
    assert set(np.unique(sample_omegas(ranged, rng, 100, progress=0.99))) == {25.0}
    stored = json.loads(json.dumps(cfg.to_dict()))  # as config.json holds it: lists
    assert TrainConfig.from_dict(stored) == cfg and TrainConfig.from_dict(stored).first_omegas == (20.0, 25.0)


@pytest.mark.parametrize("kw, match", [
    (dict(first_omegas=(20.0,), first_omegas_until=0.5),
     r"first omega 20 is not one of p\(omega\)'s values \{10, 25\}"),
    (dict(omegas=(), omega_range=(10.0, 25.0), first_omegas=(30.0,), first_omegas_until=0.5),
     r"first omega 30 lies outside p\(omega\)'s range \[10, 25\]"),
    (dict(first_omegas=(), first_omegas_until=0.5), "needs the first omegas"),
    (dict(first_omegas=(25.0,), first_omegas_until=0.0), r"must lie in \(0, 1\]"),
    (dict(first_omegas=(25.0,), first_omegas_until=1.5), r"must lie in \(0, 1\]"),
    (dict(first_omegas=(25.0,), first_omegas_until=True), r"must be a number in \(0, 1\], got True"),
    (dict(first_omegas=(25.0,), first_omegas_until=math.nan), r"must be a number in \(0, 1\], got nan"),
    (dict(first_omegas=("25",), first_omegas_until=0.5), "first omegas must be numbers, got '25'"),
    (dict(first_omegas=(True,), first_omegas_until=0.5), "first omegas must be numbers, got True"),
])
def test_bad_first_omegas_are_one_line_errors(kw, match):
    with pytest.raises(CpgbenchError, match=match):
        TrainConfig(**{"omegas": (10.0, 25.0), **kw})


def test_the_curriculum_flags_go_together_and_the_header_names_the_curriculum():
    from clirun import run_script

    p = run_script("train_learned", "--first-omegas", "25", "--out", "unused")
    assert p.returncode == 2 and "--first-omegas and --first-omegas-until go together" in p.stderr
    assert "Traceback" not in p.stderr
    from cpgbench_scripts import train_learned as mod

    cfg = mod.config_from_args(mod.make_parser().parse_args(["--first-omegas", "20", "25", "--first-omegas-until",
                                                             "0.45"]))
    assert (cfg.omegas, cfg.first_omegas, cfg.first_omegas_until) == ((10.0, 15.0, 20.0, 25.0), (20.0, 25.0), 0.45)
    assert "p(omega) = {10, 15, 20, 25} ({20, 25} for the first 45% of the run)" in mod.header(cfg, "clock-gain4",
                                                                                              "runs/x", False)


def test_a_longer_budget_is_refused_where_it_would_move_the_end_of_the_first_omegas():
    from learned.trainer import budget_change
    old = TrainConfig(timesteps=2_000_000, first_omegas=(25.0,), first_omegas_until=0.45)
    new = TrainConfig(timesteps=3_000_000, first_omegas=(25.0,), first_omegas_until=0.45)
    with pytest.raises(CpgbenchError, match="would move the end of the first omegas"):
        budget_change(old, new, 1_000_000)  # past 0.45 of 2e6, before 0.45 of 3e6
    assert budget_change(old, new, 1_500_000)["to"] == 3_000_000  # past both


@pytest.mark.parametrize("done, want", [(0, {25.0}), (1, {10.0, 25.0})])
def test_a_rollout_draws_its_episodes_omegas_from_the_curriculum(tmp_path, done, want):
    """Every step of a rollout (episodes cut at 25 steps, so omegas are drawn again within it) is at a first omega
    before the curriculum's end, at p(omega) after it."""
    cfg = TrainConfig(variant="cvae", omegas=(10.0, 25.0), first_omegas=(25.0,), first_omegas_until=0.5,
                      timesteps=2 * 3 * 90, num_envs=3, n_steps=90, minibatches=2, epochs=1, workers=0)
    from cpgbench.vector import BatchVectorEnv
    from learned.trainer import Trainer

    tr = Trainer(cfg, str(tmp_path), progress=False)
    tr.envs.close()
    tr.envs = BatchVectorEnv(cfg.env_id, cfg.num_envs, workers=0, max_episode_steps=25)
    tr.timesteps = done * cfg.num_envs * cfg.n_steps  # the start of rollout 1 or 2 of 2
    tr._start_segment()
    ro, _ = tr.collect()
    tr.envs.close()
    assert set(np.unique(ro.flat()["omega"].numpy())) == want
