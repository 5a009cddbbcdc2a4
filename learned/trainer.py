"""The training loop: collect a rollout on the vector env, compute rewards (Eq. 3.5) and GAE, update (PPO +
lambda * ELBO), log, checkpoint atomically, resume exactly.

Per step t and env e (omega_e drawn from p(omega) at each episode start):

    mu_t = E[q(s | o_t, omega)]      s_hat_{t+1} = mu_t + dt V_omega(mu_t)      a_t ~ pi(. | mu_t, s_hat_{t+1})
    r_t = r^e_t + r^i_{t+1},  r^i_{t+1} = -beta || mu_{t+1} - s_hat_{t+1} ||^2              (Eq. 3.5)

The intrinsic term credited to a_t compares the state it led to, s_{t+1} (the encoding of the *next*
observation — at an episode end, of the final observation from ``infos["final_obs"]``), with the state the
field predicted from s_t: it is Eq. 3.5's r^i_{t+1}, the one a_t can influence.  It uses encoder means
(computed without gradient at collection time).  The clock recipe predicts with its clock instead
(:mod:`learned.clock`), normalizes the term and ramps it in; extensions (:mod:`learned.extensions`) add their own
rewards to it.  The total reward is normalized like VecNormalize does.

Exact resume: at every checkpoint (every ``checkpoint_every`` updates) all envs are re-seeded from
(seed, update) and start new episodes, in an uninterrupted run just as in a resumed one; the checkpoint holds
weights, Adam state, normalizer statistics, counters and the torch RNG, so ``--resume`` continues bit-for-bit.
"""

from __future__ import annotations

import csv
import os
import sys
import time

import numpy as np
import torch
from tqdm import tqdm

from cpgbench.envs import robot_spec
from cpgbench.errors import CpgbenchError
from cpgbench.evaluator import read_csv
from cpgbench.io import LOCK_NAME, atomic_copy, atomic_path, check_writable_folder, git_commit, provenance, run_lock
from cpgbench.robots import CONTROL_DT
from cpgbench.vector import BatchVectorEnv, EnvWorkerDied
from learned import extensions
from learned.checkpoint import DamagedCheckpoint, build_agent, load_checkpoint, save_checkpoint
from learned.clock import advance, project_to_cycle
from learned.config import TrainConfig
from learned.gae import compute_gae
from learned.normalize import Normalizer
from learned.ppo import Rollout, ppo_update

PREV_CHECKPOINT = "checkpoint.prev.pt"  # the checkpoint before the last one

LOG_COLUMNS = ("update", "timesteps", "wall_s", "env_steps_per_s", "collect_s", "update_s", "ep_return",
               "ep_length", "ep_progress", "intrinsic", "intrinsic_weight", "tracking_error", "beta", "lr",
               "policy_loss", "value_loss", "entropy", "neg_elbo", "kl", "recon", "approx_kl", "clip_frac",
               *extensions.COLUMNS)
TIMING_COLUMNS = ("wall_s", "env_steps_per_s", "collect_s", "update_s")  # what two runs of one training differ in


def _in_first_omegas(cfg: TrainConfig, progress: float) -> bool:
    return bool(cfg.first_omegas) and progress < cfg.first_omegas_until


def sample_omegas(cfg: TrainConfig, rng: np.random.Generator, n: int, progress: float = 1.0) -> np.ndarray:
    """``n`` episodes' omegas at ``progress`` (a fraction of the run): drawn from the first omegas before
    ``cfg.first_omegas_until``, else from p(omega)."""
    if _in_first_omegas(cfg, progress):
        return rng.choice(np.array(cfg.first_omegas, dtype=float), n)
    if cfg.omega_range is not None:
        return rng.uniform(cfg.omega_range[0], cfg.omega_range[1], n)
    return rng.choice(np.array(cfg.omegas, dtype=float), n)


def intrinsic_weight(cfg: TrainConfig, progress: float) -> float:
    """The intrinsic term's ramp weight at ``progress`` (a fraction of the run): 1 for the thesis or no ramp."""
    if cfg.recipe == "thesis" or cfg.warmup_end <= cfg.warmup_start:
        return 1.0
    return float(np.clip((progress - cfg.warmup_start) / max(cfg.warmup_end - cfg.warmup_start, 1e-9), 0.0, 1.0))


def intrinsic_reward(cfg: TrainConfig, d2: np.ndarray, weight: float, n_pairs: int):
    """The intrinsic reward per env from d2 = ||mu_{t+1} - s_hat_{t+1}||^2, and the clock recipe's tracking error.

    The thesis: -beta * d2 (Eq. 3.5), no tracking error.  The clock recipe: the tracking error
    e = d2 / (n_pairs * r0^2) (0 on the clock, ~1 for a state at the origin), paid as -beta * weight * e."""
    if cfg.recipe == "thesis":
        return -cfg.beta * d2, None
    err = d2 / (n_pairs * cfg.r0**2)
    return -cfg.beta * weight * err, err


def landed_obs(nobs_next: np.ndarray, done: np.ndarray, final_obs: np.ndarray | None, norm: Normalizer) -> np.ndarray:
    """The normalized observation each action led to: the next one, or the final one where an episode ended."""
    target = nobs_next.copy()
    if done.any():
        target[done] = norm.obs(final_obs[done])
    return target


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
    ``new``'s, refused where the intrinsic ramp's weight (a fraction of the budget) would jump there, or where the
    curriculum over omega (``first_omegas``, also a fraction) would end on one side of it under one budget and on the
    other under the other, or where the phase-lock term's switch (a fraction too) would have paid a rollout before
    it another coefficient.  A budget that changes after the ramp has ended keeps every later weight at 1; one that
    changes before the ramp has begun, or inside the curriculum under both budgets, moves their ends (in steps) with
    the budget."""
    w_old, w_new = intrinsic_weight(old, at / old.timesteps), intrinsic_weight(new, at / new.timesteps)
    if abs(w_old - w_new) > 1e-9:
        raise CpgbenchError(f"--timesteps {new.timesteps} at a resume from {at} steps of {old.timesteps} would change "
                            f"the intrinsic ramp's weight ({w_old:.3f} -> {w_new:.3f}); resume with --timesteps "
                            f"{old.timesteps}, or once the ramp has ended")
    if _in_first_omegas(old, at / old.timesteps) != _in_first_omegas(new, at / new.timesteps):
        raise CpgbenchError(f"--timesteps {new.timesteps} at a resume from {at} steps of {old.timesteps} would move "
                            f"the end of the first omegas past this point; resume with --timesteps {old.timesteps}")
    _refuse_repaid_rollouts(old, new, at, f"--timesteps {new.timesteps}")
    return {"timesteps": at, "field": "timesteps", "from": old.timesteps, "to": new.timesteps}


def _refuse_repaid_rollouts(old: TrainConfig, new: TrainConfig, at: int, what: str) -> None:
    """A one-line error where ``new``'s phase-lock schedule (a fraction of its budget) would have paid a rollout
    before ``at`` another coefficient than ``old``'s did."""
    if old.phase_lock is None or new.phase_lock is None:
        return
    batch = new.num_envs * new.n_steps
    for s in range(0, at, batch):
        a, b = old.phase_lock.coef_at(s / old.timesteps), new.phase_lock.coef_at(s / new.timesteps)
        if a != b:
            raise CpgbenchError(f"{what} at a resume from {at} steps would change the phase-lock coefficient of the "
                                f"rollout at {s} steps ({a:g} -> {b:g}); it may change only what is paid from the "
                                "resume point on")


def phase_lock_change(old: TrainConfig, new: TrainConfig, at: int) -> dict:
    """The record of a resume at ``at`` steps that changes the phase-lock term's schedule (``until``, ``then``;
    every other setting of the term is the checkpoint's), refused where a rollout before ``at`` would have been paid
    another coefficient: the resumed run is then the run the new settings train from the start."""
    _refuse_repaid_rollouts(old, new, at, "--phase-lock-until/--phase-lock-then")
    keys = ("until", "then")
    return {"timesteps": at, "field": "phase_lock", "from": {k: getattr(old.phase_lock, k) for k in keys},
            "to": {k: getattr(new.phase_lock, k) for k in keys}}


class RolloutBuffer:
    """The (T, N, ...) arrays one rollout fills, step by step."""

    def __init__(self, n_steps: int, num_envs: int, obs_dim: int, act_dim: int, clock: bool):
        shapes = {"obs": (obs_dim,), "prev_obs": (obs_dim,), "has_prev": (), "omega": (1,), "actions": (act_dim,),
                  "logp": (), "values": (), "rewards": (), "dones": (), "terminated": (), "final_values": ()}
        if clock:
            shapes.update(clock=(obs_dim,), clock_next=(obs_dim,))
        self.arrays = {k: np.zeros((n_steps, num_envs) + s) for k, s in shapes.items()}

    def store(self, t: int, **values) -> None:
        for k, v in values.items():
            self.arrays[k][t] = v

    def rollout(self, last_values: np.ndarray, cfg: TrainConfig) -> Rollout:
        """The filled rollout with its advantages and returns (:func:`learned.gae.compute_gae`).  The clock
        recipe's prior is the clock, so every step has one (``has_prev`` 1)."""
        b = self.arrays
        adv, ret = compute_gae(b["rewards"], b["values"], last_values, b["dones"], b["terminated"],
                               b["final_values"], cfg.gamma, cfg.gae_lambda)
        has_prev = np.ones_like(b["has_prev"]) if "clock" in b else b["has_prev"]
        return Rollout(b["obs"], b["prev_obs"], has_prev, b["omega"], b["actions"], b["logp"], b["values"], adv, ret,
                       b.get("clock"), b.get("clock_next"))


def _tensor(x: np.ndarray) -> torch.Tensor:
    return torch.as_tensor(x, dtype=torch.float32)


def check_fresh_out(out: str, resume: bool) -> None:
    """A run never replaces another: without ``resume`` the output folder must be new or empty (a one-line error
    otherwise, before anything is written); a path that is a file is an error either way."""
    if os.path.exists(out) and not os.path.isdir(out):
        raise CpgbenchError(f"--out {out} is a file, not a folder")
    if not resume and os.path.isdir(out) and set(os.listdir(out)) - {LOCK_NAME}:
        what = "holds a run already" if os.path.exists(os.path.join(out, "checkpoint.pt")) else "is not empty"
        raise CpgbenchError(f"--out {out} {what}: continue it with --resume, or choose another --out")


class Trainer:
    def __init__(self, cfg: TrainConfig, out: str, resume: bool = False, progress: bool = True,
                 keep_every: int = 0):
        self.cfg, self.out, self.show = cfg, out, progress
        self.ckpt_path = os.path.join(out, "checkpoint.pt")
        check_fresh_out(out, resume)
        self.keep_every = check_keep_every(keep_every, cfg.checkpoint_every)  # updates; 0 = only the last
        spec = robot_spec(cfg.env_id)
        self.obs_dim, self.act_dim = spec.obs_dim, spec.action_dim
        self.update_i, self.timesteps, self.wall = 0, 0, 0.0
        self.ep_stats: list[tuple[float, int, float]] = []
        torch.set_num_threads(1)  # small networks: threads cost more than they give next to env workers
        torch.manual_seed(cfg.seed)
        self.extensions = extensions.make_extensions(cfg)
        self.agent = build_agent(cfg, self.extensions)
        self.opt = make_optimizer(self.agent, cfg.lr)
        self.norm = Normalizer(self.obs_dim, cfg.num_envs, cfg.gamma)
        for ext in self.extensions:  # one object for the run: a resume loads its statistics into it
            ext.bind(self.norm)
        self.gen = torch.Generator().manual_seed(cfg.seed)
        # the code that runs is the code at start: HEAD may move while a long run goes on
        self.commits: list[str] = []
        self.changes: list[dict] = []  # what a resume changed (budget_change, phase_lock_change)
        self.code_commit = git_commit()
        if resume:
            self._resume()
        os.makedirs(out, exist_ok=True)
        if not self.commits or self.commits[-1] != self.code_commit:
            self.commits.append(self.code_commit)  # one entry per resumed segment that ran other code
        self.envs = BatchVectorEnv(cfg.env_id, cfg.num_envs, workers=cfg.workers)
        self._rows: list[dict] = self._read_log() if resume else []

    def _resume(self) -> None:
        """Continue from ``checkpoint.pt``: weights, Adam, normalizer, counters and RNG states."""
        if not os.path.exists(self.ckpt_path):
            raise CpgbenchError(f"--resume: no checkpoint at {self.ckpt_path}")
        try:
            ck = load_checkpoint(self.ckpt_path, expect=self.cfg)
        except DamagedCheckpoint as exc:  # fall back on the one before it, kept for this
            prev = os.path.join(self.out, PREV_CHECKPOINT)
            if not os.path.exists(prev):
                raise
            print(f"warning: {exc}; resuming from the checkpoint before it, {prev}", file=sys.stderr, flush=True)
            ck = load_checkpoint(prev, expect=self.cfg)
        self.changes = list(ck.get("config_changes", []))
        old_cfg = ck["config_obj"]
        if old_cfg.timesteps != self.cfg.timesteps:  # another budget: recorded, refused where the ramp would jump
            # or the curriculum's end would cross the resume point
            self.changes.append(budget_change(old_cfg, self.cfg, ck["timesteps"]))
        if old_cfg.phase_lock != self.cfg.phase_lock:  # another later coefficient: recorded, refused where it would
            # have paid an earlier rollout otherwise
            self.changes.append(phase_lock_change(old_cfg, self.cfg, ck["timesteps"]))
        try:
            self.agent.load_state_dict(ck["model"])
        except RuntimeError:
            raise CpgbenchError(f"{self.ckpt_path}: its weights do not fit this config") from None
        self.opt.load_state_dict(ck["optimizer"])
        self.norm.load(ck["normalizer"])
        self.update_i, self.timesteps, self.wall = ck["update"], ck["timesteps"], ck["wall_s"]
        torch.set_rng_state(ck["torch_rng"])
        self.gen.set_state(ck["gen_rng"])
        self.ep_stats = [tuple(x) for x in ck.get("ep_stats", [])]
        old = ck.get("provenance", {})
        self.commits = list(old.get("git_commits", [old["git_commit"]] if "git_commit" in old else []))

    # ------------------------------------------------------------------ episode starts
    def _progress(self) -> float:
        """The fraction of the run's budget done."""
        return self.timesteps / self.cfg.timesteps

    def _start_segment(self) -> None:
        """Re-seed every env and draw fresh omegas: done at the start and after every checkpoint."""
        n = self.cfg.num_envs
        seg_seed = self.cfg.seed * 1_000_003 + self.update_i
        self.rng = np.random.default_rng(seg_seed)
        obs, _ = self.envs.reset(seed=[seg_seed * 16 + i for i in range(n)], options={"rebuild": self.update_i > 0})
        self.nobs = self.norm.obs(obs, update=True)
        self.omega = sample_omegas(self.cfg, self.rng, n, self._progress())
        self.has_prev = np.zeros(n)
        self.prev_nobs = np.zeros((n, self.obs_dim))
        self.norm.returns[:] = 0.0
        self.ep_ret, self.ep_prog, self.ep_len = np.zeros(n), np.zeros(n), np.zeros(n, dtype=int)
        self.clock = self._clock_start(self.nobs, self.omega) if self.cfg.recipe == "clock" else None
        for ext in self.extensions:
            ext.reset(n)

    def _clock_start(self, nobs: np.ndarray, omega: np.ndarray) -> np.ndarray:
        """The clock recipe's c_0: each pair of the first encoding, moved onto the limit cycle."""
        with torch.no_grad():
            mu, _ = self.agent.encode(_tensor(nobs), _tensor(omega[:, None]))
        return project_to_cycle(mu.numpy().astype(float), self.cfg.r0)

    # ------------------------------------------------------------------ collect
    @torch.inference_mode()  # no autograd bookkeeping at all: the rollout leaves as numpy arrays
    def collect(self) -> tuple[Rollout, dict]:
        """One rollout of ``n_steps`` steps per env, and what it logs."""
        cfg = self.cfg
        buf = RolloutBuffer(cfg.n_steps, cfg.num_envs, self.obs_dim, self.act_dim, clock=self.clock is not None)
        progress = self._progress()  # the same for the whole rollout: the counters move at the update
        weight = intrinsic_weight(cfg, progress)
        sums = {"intrinsic": 0.0, "tracking_error": 0.0}
        # the encoder mean of the current observation: computed once per step and reused as the next step's mu_t
        # (the intrinsic reward's mu_{t+1} is the same encoding wherever no episode ended)
        mu = None
        for t in range(cfg.n_steps):
            mu = self._step(buf, t, mu, weight, progress, sums)
        last_v = self.agent.value(_tensor(self.nobs), _tensor(self.omega[:, None])).numpy()
        tracked = self.clock is not None and self.agent.rep is not None and cfg.beta > 0
        log = {"intrinsic": sums["intrinsic"] / cfg.n_steps, "intrinsic_weight": weight,
               "tracking_error": sums["tracking_error"] / cfg.n_steps if tracked else float("nan"), "beta": cfg.beta}
        for ext in self.extensions:
            log.update(ext.rollout_log(cfg.n_steps))
        return buf.rollout(last_v, cfg), log

    def _step(self, buf: RolloutBuffer, t: int, mu: torch.Tensor | None, weight: float, progress: float,
              sums: dict) -> torch.Tensor | None:
        """One control step of every env, stored at ``buf[t]``; returns the next step's mu_t (or ``None``)."""
        agent = self.agent
        o, w = _tensor(self.nobs), _tensor(self.omega[:, None])
        clock_next = None
        if self.clock is not None:
            clock_next = advance(self.clock, self.omega, CONTROL_DT, self.cfg.oscillator, self.cfg.r0)
            buf.store(t, clock=self.clock, clock_next=clock_next)
        cn = None if clock_next is None else _tensor(clock_next)
        if agent.rep is not None and mu is None:
            mu, _ = agent.encode(o, w)
        dist = agent.dist_from_mu(o, agent.policy_encoding(o, w, mu), w, cn)
        a = dist.sample()
        logp = dist.log_prob(a).sum(-1)
        v = agent.value(o, w)
        # the env sees actions clipped to its box (as SB3 does); the Gaussian sample is stored for the update
        raw_obs, r_e, term, trunc, info = self.envs.step(np.clip(a.numpy(), -1.0, 1.0))
        if not np.all(np.isfinite(raw_obs)):
            raise CpgbenchError(f"non-finite observation in the rollout at update {self.update_i}, step {t}")
        done = term | trunc
        nobs_next = self.norm.obs(raw_obs, update=True)
        reward, mu_next = r_e.copy(), None
        if agent.rep is not None and self.cfg.beta > 0:
            target = landed_obs(nobs_next, done, info.get("final_obs"), self.norm)
            mu_next, _ = agent.encode(_tensor(target), w)
            reward = reward + self._intrinsic(mu, mu_next, w, cn, target, done, weight, progress, sums)
        final_v = self._truncation_values(trunc, info, w)
        buf.store(t, obs=self.nobs, prev_obs=self.prev_nobs, has_prev=self.has_prev, omega=self.omega[:, None],
                  actions=a.numpy(), logp=logp.numpy(), values=v.numpy(), rewards=self.norm.reward(reward, done),
                  dones=done, terminated=term, final_values=final_v)
        self._end_episodes(r_e, info["progress"], done)
        return self._advance_state(done, nobs_next, clock_next, mu_next)

    def _intrinsic(self, mu, mu_next, w, cn, target, done, weight: float, progress: float, sums: dict) -> np.ndarray:
        """The intrinsic reward per env (:func:`intrinsic_reward` and every extension's), summed into ``sums``."""
        pred = self.agent.predict(mu, w) if cn is None else cn
        d2 = ((mu_next - pred) ** 2).sum(-1).numpy()
        r_i, err = intrinsic_reward(self.cfg, d2, weight, self.obs_dim // 2)
        if err is not None:
            sums["tracking_error"] += float(err.mean())
        step = extensions.Step(omega=w, clock_next=cn, next_obs=target, weight=weight, done=done, progress=progress)
        for ext in self.extensions:
            r_i = r_i + ext.reward(self.agent, step)
        sums["intrinsic"] += float(r_i.mean())
        return r_i

    def _truncation_values(self, trunc: np.ndarray, info: dict, w: torch.Tensor) -> np.ndarray:
        """V(final observation) where an episode was cut by the time limit (GAE bootstraps from it), else 0."""
        final_v = np.zeros(self.cfg.num_envs)
        if trunc.any():
            fo = _tensor(self.norm.obs(info["final_obs"][trunc]))
            final_v[trunc] = self.agent.value(fo, w[torch.as_tensor(trunc)]).numpy()
        return final_v

    def _end_episodes(self, r_e: np.ndarray, progress: np.ndarray, done: np.ndarray) -> None:
        """Episode statistics; where an episode ended, no previous state and a fresh omega."""
        self.ep_ret += r_e
        self.ep_prog += progress
        self.ep_len += 1
        for e in np.flatnonzero(done):
            self.ep_stats.append((float(self.ep_ret[e]), int(self.ep_len[e]), float(self.ep_prog[e])))
        self.ep_ret[done], self.ep_prog[done], self.ep_len[done] = 0.0, 0.0, 0
        # next step: the previous state is this step's, except where a new episode began
        self.prev_nobs = np.where(done[:, None], 0.0, self.nobs)
        self.has_prev = np.where(done, 0.0, 1.0)
        if done.any():
            self.omega[done] = sample_omegas(self.cfg, self.rng, int(done.sum()), self._progress())

    def _advance_state(self, done: np.ndarray, nobs_next: np.ndarray, clock_next: np.ndarray | None,
                       mu_next: torch.Tensor | None) -> torch.Tensor | None:
        """Move on to the next observation and clock state; returns its encoding where it is known."""
        mu_new = None
        if self.agent.rep is not None and done.any():  # new episodes: new observation and new omega
            mu_new, _ = self.agent.encode(_tensor(nobs_next[done]), _tensor(self.omega[done][:, None]))
        if self.clock is not None:
            self.clock = clock_next
            if done.any():  # a new episode: its clock starts at its first encoding's phase
                self.clock[done] = project_to_cycle(mu_new.numpy().astype(float), self.cfg.r0)
        self.nobs = nobs_next
        if mu_next is None:
            return None
        mu = mu_next.clone()
        if mu_new is not None:
            mu[torch.as_tensor(done)] = mu_new
        return mu

    # ------------------------------------------------------------------ loop
    def train(self, stop_at: int = 0) -> dict:
        """Run to the end of the budget, or with ``stop_at`` > 0 to the first checkpoint at or past ``stop_at``
        steps (a later ``--resume`` continues from it as if never stopped)."""
        cfg = self.cfg
        n_updates = cfg.timesteps // (cfg.num_envs * cfg.n_steps)
        if stop_at and self.timesteps >= stop_at:  # resumed at or past the stop already
            self.envs.close()
            return self._rows[-1] if self._rows else {}
        self._start_segment()
        bar = tqdm(total=n_updates, initial=self.update_i, desc=f"{cfg.variant} {cfg.env_id}", unit="upd",
                   disable=not self.show)
        t_run = time.time() - self.wall
        try:
            while self.update_i < n_updates:
                row = self._update(t_run)
                bar.set_postfix(ret=f"{row['ep_return']:.0f}", sps=f"{row['env_steps_per_s']:.0f}",
                                intr=f"{row['intrinsic']:.2f}", elbo=f"{row['neg_elbo']:.1f}", kl=f"{row['kl']:.2f}")
                bar.update(1)
                if self.update_i % cfg.checkpoint_every == 0 or self.update_i == n_updates:
                    self.save()
                    if self.keep_every and (self.update_i % self.keep_every == 0 or self.update_i == n_updates):
                        self.keep()
                    if stop_at and self.timesteps >= stop_at:
                        break
                    if self.update_i < n_updates:
                        self._start_segment()
        finally:
            bar.close()
            self.envs.close()
        self.plot()
        return self._rows[-1] if self._rows else {}

    def _update(self, t_run: float) -> dict:
        """One rollout and one PPO update; returns (and keeps) its log row."""
        cfg = self.cfg
        t0 = time.time()
        ro, extra = self.collect()
        t1 = time.time()
        # the update runs on one thread whatever --workers is: a second thread changes the minibatches' sums (so the
        # numbers would depend on --workers), gains the default recipe nothing and collapses beside a busy
        # process (docs/performance.md); tests/test_learned.py checks --workers 0 and 2 train the same weights
        stats = ppo_update(self.agent, self.opt, ro, cfg, self.gen, self.extensions)
        t2 = time.time()
        self.update_i += 1
        self.timesteps += cfg.num_envs * cfg.n_steps
        self.wall = time.time() - t_run
        recent = self.ep_stats[-100:]

        def recent_mean(i: int) -> float:
            return float(np.mean([s[i] for s in recent])) if recent else float("nan")

        row = {**dict.fromkeys(extensions.COLUMNS, float("nan")),
               "update": self.update_i, "timesteps": self.timesteps, "wall_s": round(self.wall, 2),
               "env_steps_per_s": round(cfg.num_envs * cfg.n_steps / (t2 - t0), 1),
               "collect_s": round(t1 - t0, 3), "update_s": round(t2 - t1, 3),
               "ep_return": recent_mean(0), "ep_length": recent_mean(1), "ep_progress": recent_mean(2),
               "lr": cfg.lr, **extra, **stats}
        self._rows.append(row)
        return row

    def save(self) -> None:
        prov = provenance(seed=self.cfg.seed, timesteps=self.timesteps, wall_time_s=round(self.wall, 1),
                          env_steps_per_s=round(self.timesteps / max(self.wall, 1e-9), 1),
                          git_commit=self.code_commit, git_commits=self.commits)
        if os.path.exists(self.ckpt_path):  # the last good one, to fall back on should the new one be damaged
            atomic_copy(self.ckpt_path, os.path.join(self.out, PREV_CHECKPOINT))
        self._write_log()  # first: the checkpoint, renamed last, commits the step (a resume drops later rows)
        save_checkpoint(self.ckpt_path, {
            "model": self.agent.state_dict(), "optimizer": self.opt.state_dict(), "normalizer": self.norm.state(),
            "config": self.cfg.to_dict(), "update": self.update_i, "timesteps": self.timesteps,
            "wall_s": self.wall, "torch_rng": torch.get_rng_state(), "gen_rng": self.gen.get_state(),
            "ep_stats": [list(x) for x in self.ep_stats[-100:]], "provenance": prov, "config_changes": self.changes,
        })

    def keep(self) -> str:
        """A copy of the checkpoint just saved, as ``checkpoints/step-<timesteps>.pt`` (written atomically), for
        choosing a checkpoint afterwards (``scripts/select_checkpoint.py``); returns its path."""
        path = os.path.join(self.out, "checkpoints", f"step-{self.timesteps:09d}.pt")
        os.makedirs(os.path.dirname(path), exist_ok=True)
        atomic_copy(self.ckpt_path, path)
        return path

    def _write_log(self) -> None:
        path = os.path.join(self.out, "progress.csv")
        with atomic_path(path) as tmp, open(tmp, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=LOG_COLUMNS, extrasaction="ignore")
            w.writeheader()
            w.writerows(self._rows)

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


WORKER_RESTARTS = 3  # an env worker that dies: the run continues from its last checkpoint, up to this often


def train(cfg: TrainConfig, out: str, resume: bool = False, progress: bool = True, keep_every: int = 0,
          stop_at: int = 0) -> dict:
    """Train (or, with ``resume``, continue) into ``out``, held by this process for the run (a second run on the
    same folder is a one-line error); ``stop_at`` > 0: stop at the first checkpoint at or past that many steps."""
    check_fresh_out(out, resume)
    check_writable_folder(out)
    with run_lock(out):
        for restart in range(WORKER_RESTARTS + 1):
            try:
                return Trainer(cfg, out, resume=resume, progress=progress, keep_every=keep_every).train(stop_at)
            except EnvWorkerDied as exc:
                if restart == WORKER_RESTARTS:
                    raise CpgbenchError(f"{exc}; gave up after {WORKER_RESTARTS} restarts (continue with "
                                        "--resume)") from None
                resume = os.path.exists(os.path.join(out, "checkpoint.pt"))  # else: the first segment again
                print(f"warning: {exc}; continuing from {'the last checkpoint' if resume else 'the start'} "
                      f"with new workers (restart {restart + 1} of {WORKER_RESTARTS})", file=sys.stderr, flush=True)
