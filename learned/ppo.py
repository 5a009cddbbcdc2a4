"""The PPO update (clipped surrogate + value loss + lambda * negative ELBO, and any extension's losses), on a
filled rollout buffer."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch

from learned.config import TrainConfig
from learned.extensions import Extension
from learned.model import Agent

STAT_KEYS = ("policy_loss", "value_loss", "entropy", "neg_elbo", "kl", "recon", "approx_kl", "clip_frac")


@dataclass
class Rollout:
    """(T, N, ...) arrays of one rollout, as collected by :mod:`learned.trainer`."""

    obs: np.ndarray
    prev_obs: np.ndarray
    has_prev: np.ndarray
    omega: np.ndarray
    actions: np.ndarray
    logp: np.ndarray
    values: np.ndarray
    advantages: np.ndarray
    returns: np.ndarray
    clock: np.ndarray | None = None  # the clock recipe: c_t (KL prior mean) and c_{t+1} (policy input)
    clock_next: np.ndarray | None = None

    def flat(self) -> dict[str, torch.Tensor]:
        def f(x):
            return torch.as_tensor(x.reshape(x.shape[0] * x.shape[1], *x.shape[2:]), dtype=torch.float32)

        return {k: f(getattr(self, k)) for k in self.__dataclass_fields__ if getattr(self, k) is not None}


def ppo_losses(logp: torch.Tensor, old_logp: torch.Tensor, advantages: torch.Tensor, values: torch.Tensor,
               returns: torch.Tensor, clip: float) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """PPO's clipped surrogate and value loss on one minibatch, and the probability ratio.

    ratio = exp(logp - old_logp); A = the advantages normalized over the minibatch (mean 0, std 1 + 1e-8);
    policy loss = -mean(min(ratio * A, clip(ratio, 1 - clip, 1 + clip) * A)); value loss = mean((V - R)^2)."""
    ratio = (logp - old_logp).exp()
    adv = (advantages - advantages.mean()) / (advantages.std() + 1e-8)
    policy_loss = -torch.min(ratio * adv, ratio.clamp(1 - clip, 1 + clip) * adv).mean()
    value_loss = ((values - returns) ** 2).mean()
    return policy_loss, value_loss, ratio


def _encodings(agent: Agent, m: dict[str, torch.Tensor]):
    """(mu_t, its log std, mu_{t-1}) of a minibatch ``m``: the clock recipe needs no o_{t-1} (the clock's c_t is
    the prior mean); the thesis encodes o_t and o_{t-1} in one pass, shared by the policy and the ELBO."""
    if agent.rep is None:
        return None, None, None
    obs, w = m["obs"], m["omega"]
    if "clock" in m:
        mu, logstd = agent.encode(obs, w)
        return mu, logstd, None
    enc_mu, enc_logstd = agent.encode(torch.cat([obs, m["prev_obs"]]), torch.cat([w, w]))
    n = len(obs)
    return enc_mu[:n], enc_logstd[:n], enc_mu[n:]


def _minibatch_loss(agent: Agent, m: dict, cfg: TrainConfig, extensions: Sequence[Extension],
                    stats: dict) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The minibatch ``m``'s total loss (its parts added to ``stats``), its new log-probs and ratio."""
    obs, w, clock = m["obs"], m["omega"], m.get("clock")
    mu, logstd, mu_prev = _encodings(agent, m)
    dist = agent.dist_from_mu(obs, agent.policy_encoding(obs, w, mu), w, m.get("clock_next"))
    logp = dist.log_prob(m["actions"]).sum(-1)
    pg, v_loss, ratio = ppo_losses(logp, m["logp"], m["advantages"], agent.value(obs, w), m["returns"], cfg.clip)
    ent = dist.entropy().sum(-1).mean()
    loss = pg + cfg.vf_coef * v_loss - cfg.ent_coef * ent
    if agent.rep is not None and cfg.lam > 0:
        ne, kl, rc = agent.neg_elbo_from(obs, mu, logstd, mu_prev, m["has_prev"], w, cfg.sigma_o, clock)
        loss = loss + cfg.lam * ne.mean()
        with torch.no_grad():
            stats["neg_elbo"] += float(ne.mean())
            stats["kl"] += float(kl.sum() / m["has_prev"].sum().clamp_min(1))
            stats["recon"] += float(rc.mean())
    for ext in extensions:
        terms, logs = ext.losses(agent, m)
        for term in terms:
            loss = loss + term
        for k, v in logs.items():
            stats[k] = stats.get(k, 0.0) + v
    stats["policy_loss"] += float(pg.detach())
    stats["value_loss"] += float(v_loss.detach())
    stats["entropy"] += float(ent.detach())
    return loss, logp, ratio


def clip_groups(agent: Agent, extensions: Sequence[Extension]) -> list[list[torch.nn.Parameter]]:
    """The parameter groups whose gradients are clipped together: the agent's own, then each extension's."""
    prefixes = tuple(p for ext in extensions for p in ext.prefixes())
    own = [p for name, p in agent.named_parameters() if not name.startswith(prefixes)]
    return [own] + [list(getattr(agent, name).parameters()) for ext in extensions for name in ext.module_names]


def minibatch_step(agent: Agent, opt: torch.optim.Optimizer, m: dict, cfg: TrainConfig,
                   extensions: Sequence[Extension], groups: list, stats: dict) -> None:
    """One gradient step on the minibatch ``m`` (a dict of the flat rollout's fields, as :meth:`Rollout.flat`):
    loss, backward, clipping per group (:func:`clip_groups`), optimizer step; its diagnostics added to ``stats``."""
    loss, logp, ratio = _minibatch_loss(agent, m, cfg, extensions, stats)
    opt.zero_grad(set_to_none=True)
    loss.backward()
    for params in groups:
        torch.nn.utils.clip_grad_norm_(params, cfg.max_grad_norm)
    opt.step()
    with torch.no_grad():
        log_ratio = logp - m["logp"]
        stats["approx_kl"] += float(((log_ratio.exp() - 1) - log_ratio).mean())
        stats["clip_frac"] += float(((ratio - 1).abs() > cfg.clip).float().mean())


def ppo_update(agent: Agent, opt: torch.optim.Optimizer, ro: Rollout, cfg: TrainConfig, gen: torch.Generator,
               extensions: Sequence[Extension] = ()) -> dict[str, float]:
    """``epochs`` passes of ``minibatches`` minibatches (:func:`minibatch_step`); returns mean losses and
    diagnostics.  Each extension's modules are clipped on their own, the rest of the agent together
    (:mod:`learned.extensions.base`)."""
    b = ro.flat()
    n = b["obs"].shape[0]
    mb = n // cfg.minibatches
    stats = dict.fromkeys(STAT_KEYS, 0.0)
    groups = clip_groups(agent, extensions)
    for _ in range(cfg.epochs):
        perm = torch.randperm(n, generator=gen)
        shuffled = {k: v[perm] for k, v in b.items()}  # one gather per epoch; each minibatch is then a view
        for i in range(cfg.minibatches):
            minibatch_step(agent, opt, {k: v[i * mb : (i + 1) * mb] for k, v in shuffled.items()}, cfg, extensions,
                           groups, stats)
    count = cfg.epochs * cfg.minibatches
    return {k: v / count for k, v in stats.items()}
