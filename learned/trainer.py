"""The training loop: collect a rollout on the vector env, compute rewards (Eq. 3.5) and GAE, update (PPO +
lambda * ELBO), log, checkpoint atomically, resume exactly.

Per step t and env e (omega_e drawn from p(omega) at each episode start):

    mu_t = E[q(s | o_t, omega)]      s_hat_{t+1} = mu_t + dt V_omega(mu_t)      a_t ~ pi(. | mu_t, s_hat_{t+1})
    r_t = r^e_t + r^i_{t+1},  r^i_{t+1} = -beta || mu_{t+1} - s_hat_{t+1} ||^2              (Eq. 3.5)

The intrinsic term credited to a_t compares the state it led to, s_{t+1} (the encoding of the *next*
observation — at an episode end, of the final observation from ``infos["final_obs"]``), with the state the
field predicted from s_t: it is Eq. 3.5's r^i_{t+1}, the one a_t can influence.  It uses encoder means
(computed without gradient at collection time).  The clock recipe's optional clock-decoding term
(``clock_decode``) adds -clock_decode * ramp * the capped error of decoding o_{t+1} from c_{t+1} alone, or, in
its gain form, +clock_decode * ramp * (the capped error of decoding it from omega alone - that error).  The
total reward is normalized like VecNormalize does.

Exact resume: at every checkpoint (every ``checkpoint_every`` updates) all envs are re-seeded from
(seed, update) and start new episodes, in an uninterrupted run just as in a resumed one; the checkpoint holds
weights, Adam state, normalizer statistics, counters and the torch RNG, so ``--resume`` continues bit-for-bit.
"""

from __future__ import annotations

import csv
import os
import shutil
import time

import numpy as np
import torch
from tqdm import tqdm

from cpgbench.envs import robot_spec
from cpgbench.errors import CpgbenchError
from cpgbench.evaluator import read_csv
from cpgbench.io import git_commit, provenance
from cpgbench.vector import BatchVectorEnv
from learned.checkpoint import build_agent, load_checkpoint, save_checkpoint
from learned.clock import advance, project_to_cycle
from learned.config import TrainConfig
from learned.gae import compute_gae
from learned.model import DECODER_PREFIXES
from learned.normalize import Normalizer
from learned.ppo import Rollout, ppo_update

LOG_COLUMNS = ("update", "timesteps", "wall_s", "env_steps_per_s", "collect_s", "update_s", "ep_return",
               "ep_length", "ep_progress", "intrinsic", "intrinsic_weight", "tracking_error", "beta", "lr",
               "policy_loss", "value_loss", "entropy", "neg_elbo", "kl", "recon", "approx_kl", "clip_frac",
               "decode_error", "decode_loss", "decode_base_error")
DECODE_CLIP = 4.0  # the clock-decoding term's per-step error is capped here (normalized observation, per dim)


def sample_omegas(cfg: TrainConfig, rng: np.random.Generator, n: int) -> np.ndarray:
    if cfg.omega_range is not None:
        return rng.uniform(cfg.omega_range[0], cfg.omega_range[1], n)
    return rng.choice(np.array(cfg.omegas, dtype=float), n)


def static_floor(cfg: TrainConfig, omega: np.ndarray, n_pairs: int, dt: float) -> np.ndarray:
    """Intrinsic penalty per unit beta paid by a non-rotating encoder: n_pairs * (dt * tangential speed)^2."""
    speed = omega if cfg.oscillator == "thesis" else omega * cfg.r0
    return n_pairs * (dt * speed) ** 2


def clock_decode_error(pred: np.ndarray, target: np.ndarray) -> np.ndarray:
    """The clock-decoding term's error per env: the mean squared error over the observation's dimensions of the
    clock decoder's prediction, capped at :data:`DECODE_CLIP` (an untrained decoder cannot swamp the reward)."""
    return np.minimum(((np.asarray(pred) - np.asarray(target)) ** 2).mean(-1), DECODE_CLIP)


def clock_decode_gain(pred: np.ndarray, base: np.ndarray, target: np.ndarray) -> np.ndarray:
    """The gain form's reward per env: the omega-only decoder's capped error less the clock decoder's (each
    :func:`clock_decode_error`, so within +-:data:`DECODE_CLIP`): 0 for a constant observation or one the clock
    does not explain, up to its variance for one that is a function of the clock's phase."""
    return clock_decode_error(base, target) - clock_decode_error(pred, target)


def intrinsic_weight(cfg: TrainConfig, progress: float) -> float:
    if cfg.recipe == "thesis" or cfg.warmup_end <= cfg.warmup_start:
        return 1.0
    return float(np.clip((progress - cfg.warmup_start) / max(cfg.warmup_end - cfg.warmup_start, 1e-9), 0.0, 1.0))


def learning_rate(cfg: TrainConfig, update_i: int, n_updates: int) -> float:
    """The rate of the update that follows ``update_i`` finished ones: ``cfg.lr``, or with ``anneal_lr``
    ``cfg.lr * (1 - update_i / n_updates)`` (CleanRL's linear decay: the first update at lr, the last at lr / n)."""
    if not cfg.anneal_lr:
        return cfg.lr
    return cfg.lr * (1.0 - update_i / max(n_updates, 1))


def adapt_beta(cfg: TrainConfig, beta: float, error: float) -> float:
    """The next beta of an adaptive run (``cfg.beta_target > 0``): a multiplicative step toward holding the
    tracking error at the target, ``log beta += beta_rate * (error / target - 1)``, kept in [beta/4, 4 beta]
    (of the configured beta).  A fixed-beta run, or a non-finite error, leaves it unchanged."""
    if cfg.beta_target <= 0 or not np.isfinite(error):
        return beta
    new = beta * float(np.exp(cfg.beta_rate * (error / cfg.beta_target - 1.0)))
    return float(np.clip(new, cfg.beta / 4.0, 4.0 * cfg.beta))


def make_optimizer(agent: torch.nn.Module, lr: float) -> torch.optim.Optimizer:
    """Adam (eps 1e-5, as SB3), with the fused CPU kernel where this torch has it (one call for all the
    parameters instead of a dozen foreach ops: measured ~15 % of a CVAE minibatch step)."""
    try:
        return torch.optim.Adam(agent.parameters(), lr=lr, eps=1e-5, fused=True)
    except (RuntimeError, TypeError):  # pragma: no cover - older torch
        return torch.optim.Adam(agent.parameters(), lr=lr, eps=1e-5, foreach=True)


def check_keep_every(keep_every: int, checkpoint_every: int) -> int:
    """``keep_every`` if it is 0 or a multiple of ``checkpoint_every`` (a copy is kept at a checkpoint), else a
    one-line error."""
    if keep_every < 0 or (keep_every and keep_every % checkpoint_every):
        raise CpgbenchError(f"--keep-every must be 0 or a multiple of --checkpoint-every ({checkpoint_every}), "
                            f"got {keep_every}")
    return keep_every


def budget_change(old: TrainConfig, new: TrainConfig, at: int) -> dict:
    """The record of a resume at ``at`` steps that changes the run's budget (``--timesteps``) from ``old``'s to
    ``new``'s, refused where the intrinsic ramp's weight (a fraction of the budget) would jump there.  A budget that
    changes after the ramp has ended keeps every later weight at 1; an annealed rate is stretched from the update
    it resumes at (README, ``--anneal-lr``)."""
    w_old, w_new = intrinsic_weight(old, at / old.timesteps), intrinsic_weight(new, at / new.timesteps)
    if abs(w_old - w_new) > 1e-9:
        raise CpgbenchError(f"--timesteps {new.timesteps} at a resume from {at} steps of {old.timesteps} would change "
                            f"the intrinsic ramp's weight ({w_old:.3f} -> {w_new:.3f}); resume with --timesteps "
                            f"{old.timesteps}, or once the ramp has ended")
    return {"timesteps": at, "field": "timesteps", "from": old.timesteps, "to": new.timesteps}


class Trainer:
    def __init__(self, cfg: TrainConfig, out: str, resume: bool = False, progress: bool = True,
                 keep_every: int = 0, change: tuple[str, ...] = ()):
        self.cfg, self.out, self.show = cfg, out, progress
        self.ckpt_path = os.path.join(out, "checkpoint.pt")
        self.keep_every = check_keep_every(keep_every, cfg.checkpoint_every)  # updates; 0 = only the last
        spec = robot_spec(cfg.env_id)
        self.obs_dim, self.act_dim = spec.obs_dim, spec.action_dim
        self.update_i, self.timesteps, self.wall = 0, 0, 0.0
        self.beta = cfg.beta  # adapted after each update when cfg.beta_target > 0 (adapt_beta)
        self.ep_stats: list[tuple[float, int, float]] = []
        torch.set_num_threads(1)  # small networks: threads cost more than they give next to env workers
        torch.manual_seed(cfg.seed)
        self.agent = build_agent(cfg)
        self.opt = make_optimizer(self.agent, cfg.lr)
        self.norm = Normalizer(self.obs_dim, cfg.num_envs, cfg.gamma)
        self.gen = torch.Generator().manual_seed(cfg.seed)
        # the code that runs is the code at start: HEAD may move while a long run goes on
        self.commits: list[str] = []
        self.changes: list[dict] = []  # config fields changed at a resume (load_checkpoint's ``allow``)
        self.code_commit = git_commit()
        if resume:
            if not os.path.exists(self.ckpt_path):
                raise CpgbenchError(f"--resume: no checkpoint at {self.ckpt_path}")
            ck = load_checkpoint(self.ckpt_path, expect=cfg, allow=change)
            self.changes = list(ck.get("config_changes", []))
            old_cfg = ck["config_obj"]
            if old_cfg.timesteps != cfg.timesteps:  # another budget: recorded, refused where the ramp would jump
                self.changes.append(budget_change(old_cfg, cfg, ck["timesteps"]))
            for k in change:
                if getattr(old_cfg, k) != getattr(cfg, k):
                    self.changes.append({"timesteps": ck["timesteps"], "field": k, "from": getattr(old_cfg, k),
                                         "to": getattr(cfg, k)})
            missing, unexpected = self.agent.load_state_dict(ck["model"], strict=False)
            other = [k for k in [*missing, *unexpected] if not k.startswith(DECODER_PREFIXES)]
            if other:
                raise CpgbenchError(f"{self.ckpt_path}: its weights do not fit this config "
                                    f"({', '.join(other[:3])} ...)")
            if not (missing or unexpected):
                self.opt.load_state_dict(ck["optimizer"])
            # else: a decoder was added or dropped (--change clock_decode / clock_decode_form): Adam starts afresh
            # over the new parameter set, the rest (normalizer, counters, RNG) continues
            self.norm.load(ck["normalizer"])
            self.update_i, self.timesteps, self.wall = ck["update"], ck["timesteps"], ck["wall_s"]
            torch.set_rng_state(ck["torch_rng"])
            self.gen.set_state(ck["gen_rng"])
            self.ep_stats = [tuple(x) for x in ck.get("ep_stats", [])]
            self.beta = float(ck.get("beta", cfg.beta))
            old = ck.get("provenance", {})
            self.commits = list(old.get("git_commits", [old["git_commit"]] if "git_commit" in old else []))
        os.makedirs(out, exist_ok=True)
        if not self.commits or self.commits[-1] != self.code_commit:
            self.commits.append(self.code_commit)  # one entry per resumed segment that ran other code
        self.envs = BatchVectorEnv(cfg.env_id, cfg.num_envs, workers=cfg.workers, target_angle=cfg.target_angle)
        self.dt = 0.0165
        self._rows: list[dict] = self._read_log() if resume else []

    # ------------------------------------------------------------------ episode starts
    def _start_segment(self) -> None:
        """Re-seed every env and draw fresh omegas: done at the start and after every checkpoint."""
        seg_seed = self.cfg.seed * 1_000_003 + self.update_i
        self.rng = np.random.default_rng(seg_seed)
        obs, _ = self.envs.reset(seed=[seg_seed * 16 + i for i in range(self.cfg.num_envs)],
                                 options={"rebuild": self.update_i > 0})
        self.nobs = self.norm.obs(obs, update=True)
        self.omega = sample_omegas(self.cfg, self.rng, self.cfg.num_envs)
        # its own stream, so that the sequence of omega draws stays the same seed's without a jitter
        self.jitter_rng = np.random.default_rng([seg_seed, 1])
        self.jitter = self._draw_jitter(self.cfg.num_envs)
        self.has_prev = np.zeros(self.cfg.num_envs)
        self.prev_nobs = np.zeros((self.cfg.num_envs, self.obs_dim))
        self.norm.returns[:] = 0.0
        self.ep_ret = np.zeros(self.cfg.num_envs)
        self.ep_prog = np.zeros(self.cfg.num_envs)
        self.ep_len = np.zeros(self.cfg.num_envs, dtype=int)
        self.clock = self._clock_start(self.nobs, self.omega) if self.cfg.recipe == "clock" else None

    def _draw_jitter(self, n: int) -> np.ndarray:
        j = self.cfg.policy_omega_jitter
        return self.jitter_rng.uniform(-j, j, n) if j > 0 else np.zeros(n)

    def _clock_start(self, nobs: np.ndarray, omega: np.ndarray) -> np.ndarray:
        """The clock recipe's c_0: each pair of the first encoding, moved onto the limit cycle."""
        with torch.no_grad():
            mu, _ = self.agent.encode(torch.as_tensor(nobs, dtype=torch.float32),
                                      torch.as_tensor(omega[:, None], dtype=torch.float32))
        return project_to_cycle(mu.numpy().astype(float), self.cfg.r0)

    # ------------------------------------------------------------------ collect
    @torch.no_grad()
    def collect(self) -> tuple[Rollout, dict]:
        cfg, N, T = self.cfg, self.cfg.num_envs, self.cfg.n_steps
        buf = {k: np.zeros((T, N) + s) for k, s in (
            ("obs", (self.obs_dim,)), ("prev_obs", (self.obs_dim,)), ("has_prev", ()), ("omega", (1,)),
            ("actions", (self.act_dim,)), ("logp", ()), ("values", ()), ("rewards", ()), ("dones", ()),
            ("terminated", ()), ("final_values", ()))}
        use_clock = cfg.recipe == "clock"
        if use_clock:
            buf["clock"] = np.zeros((T, N, self.obs_dim))
            buf["clock_next"] = np.zeros((T, N, self.obs_dim))
        fixed = cfg.policy_omega_fixed
        own_omega = cfg.policy_omega_jitter > 0 or fixed > 0  # the policy's encoding at an omega of its own
        if own_omega:
            buf["policy_omega"] = np.zeros((T, N, 1))
        n_pairs = self.obs_dim // 2
        w_int = intrinsic_weight(cfg, self.timesteps / cfg.timesteps)
        intr_sum, err_sum, dec_sum, base_sum = 0.0, 0.0, 0.0, 0.0
        decode = cfg.clock_decode > 0
        gain = decode and cfg.clock_decode_form == "gain"
        beta = self.beta
        nobs = self.nobs
        # encoder mean of the current observation: computed once per step and reused as next step's mu_t
        # (the intrinsic reward's mu_{t+1} is the same encoding wherever no episode ended)
        mu = None
        for t in range(T):
            o = torch.as_tensor(nobs, dtype=torch.float32)
            w = torch.as_tensor(self.omega[:, None], dtype=torch.float32)
            clock_next = None
            if use_clock:
                clock_next = advance(self.clock, self.omega, self.dt, cfg.oscillator, cfg.r0)
                buf["clock"][t], buf["clock_next"][t] = self.clock, clock_next
            cn = None if clock_next is None else torch.as_tensor(clock_next, dtype=torch.float32)
            c = None if clock_next is None else torch.as_tensor(self.clock, dtype=torch.float32)
            if self.agent.rep is not None and mu is None:
                mu, _ = self.agent.encode(o, w)
            mu_pi = mu
            if own_omega:
                w_pi = torch.as_tensor((np.full(N, fixed) if fixed > 0 else self.omega + self.jitter)[:, None],
                                       dtype=torch.float32)
                mu_pi = self.agent.encode(o, w_pi)[0]
                buf["policy_omega"][t] = w_pi.numpy()
            dist = self.agent.dist_from_mu(o, mu_pi, w, cn, c)
            a = dist.sample()
            logp = dist.log_prob(a).sum(-1)
            v = self.agent.value(o, w)
            # the env sees actions clipped to its box (as SB3 does); the Gaussian sample is stored for the update
            raw_obs, r_e, term, trunc, info = self.envs.step(np.clip(a.numpy(), -1.0, 1.0))
            if not np.all(np.isfinite(raw_obs)):
                raise CpgbenchError(f"non-finite observation in the rollout at update {self.update_i}, step {t}")
            done = term | trunc
            nobs_next = self.norm.obs(raw_obs, update=True)
            reward = r_e.copy()
            mu_next = None
            if self.agent.rep is not None and cfg.beta > 0:
                # encoding of the state each action led to: the final observation where an episode ended
                target = nobs_next.copy()
                if done.any():
                    target[done] = self.norm.obs(info["final_obs"][done])
                mu_next, _ = self.agent.encode(torch.as_tensor(target, dtype=torch.float32), w)
                pred = cn if use_clock else self.agent.predict(mu, w)
                d2 = ((mu_next - pred) ** 2).sum(-1).numpy()
                if use_clock:  # the tracking error: the clock recipe's normalized term, logged and adapted on
                    err = d2 / (n_pairs * cfg.r0**2)
                    err_sum += float(err.mean())
                if cfg.recipe == "thesis":
                    r_i = -beta * d2
                elif not cfg.intrinsic_norm:
                    r_i = -beta * w_int * d2
                elif use_clock:
                    r_i = -beta * w_int * err
                else:
                    r_i = -beta * w_int * d2 / static_floor(cfg, self.omega, n_pairs, self.dt)
                if decode:  # the state each action led to, decoded from the clock alone
                    pred_c = self.agent.decode_clock(cn, w).numpy()
                    dec = clock_decode_error(pred_c, target)
                    dec_sum += float(dec.mean())
                    if gain:  # against the omega-only decoder: pays for what the clock's phase explains
                        g = clock_decode_gain(pred_c, self.agent.decode_omega(w).numpy(), target)
                        base_sum += float((g + dec).mean())  # the omega-only decoder's error, e_0 = gain + e_c
                        r_i = r_i + cfg.clock_decode * w_int * g
                    else:
                        r_i = r_i - cfg.clock_decode * w_int * dec
                reward = reward + r_i
                intr_sum += float(r_i.mean())
            final_v = np.zeros(N)
            if trunc.any():
                fo = torch.as_tensor(self.norm.obs(info["final_obs"][trunc]), dtype=torch.float32)
                final_v[trunc] = self.agent.value(fo, w[torch.as_tensor(trunc)]).numpy()
            buf["obs"][t], buf["prev_obs"][t], buf["has_prev"][t] = nobs, self.prev_nobs, self.has_prev
            buf["omega"][t, :, 0] = self.omega
            buf["actions"][t], buf["logp"][t], buf["values"][t] = a.numpy(), logp.numpy(), v.numpy()
            buf["rewards"][t] = self.norm.reward(reward, done)
            buf["dones"][t], buf["terminated"][t], buf["final_values"][t] = done, term, final_v
            self.ep_ret += r_e
            self.ep_prog += info["progress"]
            self.ep_len += 1
            for e in np.flatnonzero(done):
                self.ep_stats.append((float(self.ep_ret[e]), int(self.ep_len[e]), float(self.ep_prog[e])))
            self.ep_ret[done], self.ep_prog[done], self.ep_len[done] = 0.0, 0.0, 0
            # next step: the previous state is this step's, except where a new episode began
            self.prev_nobs = np.where(done[:, None], 0.0, nobs)
            self.has_prev = np.where(done, 0.0, 1.0)
            if done.any():
                self.omega[done] = sample_omegas(cfg, self.rng, int(done.sum()))
                self.jitter[done] = self._draw_jitter(int(done.sum()))
            mu_new = None
            if self.agent.rep is not None and done.any():  # new episodes: new observation and new omega
                mu_new, _ = self.agent.encode(torch.as_tensor(nobs_next[done], dtype=torch.float32),
                                              torch.as_tensor(self.omega[done][:, None], dtype=torch.float32))
            if use_clock:
                self.clock = clock_next
                if done.any():  # a new episode: its clock starts at its first encoding's phase
                    self.clock[done] = project_to_cycle(mu_new.numpy().astype(float), cfg.r0)
            if mu_next is None:
                mu = None
            else:
                mu = mu_next.clone()
                if mu_new is not None:
                    mu[torch.as_tensor(done)] = mu_new
            nobs = nobs_next
        self.nobs = nobs
        o = torch.as_tensor(nobs, dtype=torch.float32)
        last_v = self.agent.value(o, torch.as_tensor(self.omega[:, None], dtype=torch.float32)).numpy()
        adv, ret = compute_gae(buf["rewards"], buf["values"], last_v, buf["dones"], buf["terminated"],
                               buf["final_values"], cfg.gamma, cfg.gae_lambda)
        ro = Rollout(buf["obs"], buf["prev_obs"], buf["has_prev"] if not use_clock else np.ones((T, N)),
                     buf["omega"], buf["actions"], buf["logp"], buf["values"], adv, ret,
                     buf.get("clock"), buf.get("clock_next"), buf.get("policy_omega"))
        tracked = use_clock and self.agent.rep is not None and cfg.beta > 0
        return ro, {"intrinsic": intr_sum / T, "intrinsic_weight": w_int,
                    "tracking_error": err_sum / T if tracked else float("nan"), "beta": beta,
                    "decode_error": dec_sum / T if decode else float("nan"),
                    "decode_base_error": base_sum / T if gain else float("nan")}

    # ------------------------------------------------------------------ loop
    def train(self) -> dict:
        cfg = self.cfg
        n_updates = cfg.timesteps // (cfg.num_envs * cfg.n_steps)
        self._start_segment()
        bar = tqdm(total=n_updates, initial=self.update_i, desc=f"{cfg.variant} {cfg.env_id}", unit="upd",
                   disable=not self.show)
        t_run = time.time() - self.wall
        try:
            while self.update_i < n_updates:
                t0 = time.time()
                ro, extra = self.collect()
                t1 = time.time()
                # the update runs while the env workers idle: give it the cores the workers were using
                torch.set_num_threads(max(1, min(cfg.workers, os.cpu_count() or 1)))
                lr = learning_rate(cfg, self.update_i, n_updates)
                for group in self.opt.param_groups:
                    group["lr"] = lr
                stats = ppo_update(self.agent, self.opt, ro, cfg, self.gen)
                torch.set_num_threads(1)
                if extra["intrinsic_weight"] >= 1.0:  # the lock is held as a constraint once the ramp is over
                    self.beta = adapt_beta(cfg, self.beta, extra["tracking_error"])
                t2 = time.time()
                self.update_i += 1
                self.timesteps += cfg.num_envs * cfg.n_steps
                self.wall = time.time() - t_run
                recent = self.ep_stats[-100:]
                row = {"update": self.update_i, "timesteps": self.timesteps, "wall_s": round(self.wall, 2),
                       "env_steps_per_s": round(cfg.num_envs * cfg.n_steps / (t2 - t0), 1),
                       "collect_s": round(t1 - t0, 3), "update_s": round(t2 - t1, 3),
                       "ep_return": float(np.mean([r for r, _, _ in recent])) if recent else float("nan"),
                       "ep_length": float(np.mean([n for _, n, _ in recent])) if recent else float("nan"),
                       "ep_progress": float(np.mean([p for _, _, p in recent])) if recent else float("nan"),
                       "lr": lr, **extra, **stats}
                self._rows.append(row)
                bar.set_postfix(ret=f"{row['ep_return']:.0f}", sps=f"{row['env_steps_per_s']:.0f}",
                                intr=f"{extra['intrinsic']:.2f}", elbo=f"{stats['neg_elbo']:.1f}",
                                kl=f"{stats['kl']:.2f}")
                bar.update(1)
                if self.update_i % cfg.checkpoint_every == 0 or self.update_i == n_updates:
                    self.save()
                    if self.keep_every and (self.update_i % self.keep_every == 0 or self.update_i == n_updates):
                        self.keep()
                    if self.update_i < n_updates:
                        self._start_segment()
        finally:
            bar.close()
            self.envs.close()
        self.plot()
        return self._rows[-1] if self._rows else {}

    def save(self) -> None:
        prov = provenance(seed=self.cfg.seed, timesteps=self.timesteps, wall_time_s=round(self.wall, 1),
                          env_steps_per_s=round(self.timesteps / max(self.wall, 1e-9), 1),
                          git_commit=self.code_commit, git_commits=self.commits)
        save_checkpoint(self.ckpt_path, {
            "model": self.agent.state_dict(), "optimizer": self.opt.state_dict(), "normalizer": self.norm.state(),
            "config": self.cfg.to_dict(), "update": self.update_i, "timesteps": self.timesteps,
            "wall_s": self.wall, "torch_rng": torch.get_rng_state(), "gen_rng": self.gen.get_state(),
            "ep_stats": [list(x) for x in self.ep_stats[-100:]], "beta": self.beta, "provenance": prov,
            "config_changes": self.changes,
        })
        self._write_log()

    def keep(self) -> str:
        """A copy of the checkpoint just saved, as ``checkpoints/step-<timesteps>.pt`` (written atomically), for
        choosing a checkpoint afterwards (``scripts/select_checkpoint.py``); returns its path."""
        path = os.path.join(self.out, "checkpoints", f"step-{self.timesteps:09d}.pt")
        os.makedirs(os.path.dirname(path), exist_ok=True)
        shutil.copyfile(self.ckpt_path, path + ".tmp")
        os.replace(path + ".tmp", path)
        return path

    def _write_log(self) -> None:
        path = os.path.join(self.out, "progress.csv")
        with open(path + ".tmp", "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=LOG_COLUMNS, extrasaction="ignore")
            w.writeheader()
            w.writerows(self._rows)
        os.replace(path + ".tmp", path)

    def _read_log(self) -> list[dict]:
        path = os.path.join(self.out, "progress.csv")
        if not os.path.exists(path):
            return []
        # numbers parsed as the evaluator's CSVs are (counters stay ints); a column added since the log was
        # written reads as NaN (written back empty)
        rows = [{k: float("nan") if v == "" else v for k, v in r.items()} for r in read_csv(path)]
        return [r for r in rows if r["update"] <= self.update_i]

    def plot(self) -> None:
        plot_progress(self._rows, self.cfg, os.path.join(self.out, "curve.png"))


def plot_progress(rows: list[dict], cfg: TrainConfig, path: str) -> None:
    """The training curve (extrinsic return, intrinsic reward, -ELBO / KL against env steps) of a run's log rows,
    written atomically to ``path`` (nothing for no rows)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not rows:
        return
    x = [r["timesteps"] for r in rows]
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6))
    axes[0].plot(x, [r["ep_return"] for r in rows])
    axes[0].set_title("mean extrinsic episode return (last 100)")
    axes[1].plot(x, [r["intrinsic"] for r in rows])
    axes[1].set_title("mean intrinsic reward per step")
    axes[2].plot(x, [r["neg_elbo"] for r in rows], label="-ELBO")
    axes[2].plot(x, [r["kl"] for r in rows], label="KL")
    axes[2].legend()
    for ax in axes:
        ax.set_xlabel("env steps")
    fig.suptitle(f"{cfg.variant} on {cfg.env_id}, p(omega)="
                 f"{cfg.omega_range or cfg.omegas}, beta={cfg.beta}, lambda={cfg.lam}")
    fig.tight_layout()
    fig.savefig(path + ".tmp.png", dpi=100)
    plt.close(fig)
    os.replace(path + ".tmp.png", path)


def train(cfg: TrainConfig, out: str, resume: bool = False, progress: bool = True, keep_every: int = 0,
          change: tuple[str, ...] = ()) -> dict:
    return Trainer(cfg, out, resume=resume, progress=progress, keep_every=keep_every, change=change).train()

