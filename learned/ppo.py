"""The PPO update (clipped surrogate + value loss + lambda * negative ELBO), on a filled rollout buffer."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from learned.config import TrainConfig
from learned.model import DECODER_PREFIXES, Agent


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
    policy_omega: np.ndarray | None = None  # a policy omega jitter or fixed omega: what the policy's encoding is given

    def flat(self) -> dict[str, torch.Tensor]:
        def f(x):
            return torch.as_tensor(x.reshape(x.shape[0] * x.shape[1], *x.shape[2:]), dtype=torch.float32)

        return {k: f(getattr(self, k)) for k in self.__dataclass_fields__ if getattr(self, k) is not None}


def ppo_update(agent: Agent, opt: torch.optim.Optimizer, ro: Rollout, cfg: TrainConfig,
               gen: torch.Generator) -> dict[str, float]:
    """``epochs`` passes of ``minibatches`` minibatches; returns mean losses and diagnostics."""
    b = ro.flat()
    n = b["obs"].shape[0]
    mb = n // cfg.minibatches
    use_elbo = agent.rep is not None and cfg.lam > 0
    clock = "clock" in b
    stats = {k: 0.0 for k in ("policy_loss", "value_loss", "entropy", "neg_elbo", "kl", "recon", "approx_kl",
                              "clip_frac", "decode_loss")}
    decode = agent.clock_decoder is not None and clock
    base = agent.omega_decoder is not None and clock
    # the decoders are fitted beside PPO, each gradient clipped on its own: their losses must not shrink the
    # policy's step through the shared norm (without a decoder: every parameter, as before)
    own = [p for n, p in agent.named_parameters() if not n.startswith(DECODER_PREFIXES)]
    dec_params = [list(m.parameters()) for m in agent.decoders()]
    count = 0
    for _ in range(cfg.epochs):
        perm = torch.randperm(n, generator=gen)
        for i in range(cfg.minibatches):
            idx = perm[i * mb : (i + 1) * mb]
            obs, w = b["obs"][idx], b["omega"][idx]
            mu = None
            if agent.rep is not None and clock:  # the clock's c_t is the prior mean: o_{t-1} is not needed
                mu, logstd = agent.encode(obs, w)
                mu_prev = None
            elif agent.rep is not None:  # one encoder pass for o_t and o_{t-1}, shared by the policy and the ELBO
                enc_mu, enc_logstd = agent.encode(torch.cat([obs, b["prev_obs"][idx]]), torch.cat([w, w]))
                mu, mu_prev, logstd = enc_mu[:mb], enc_mu[mb:], enc_logstd[:mb]
            mu_pi = mu  # the policy's s_t: the ELBO's encoding, or one conditioned on the jittered omega
            if agent.rep is not None and "policy_omega" in b:
                mu_pi = agent.encode(obs, b["policy_omega"][idx])[0]
            dist = agent.dist_from_mu(obs, mu_pi, w, b["clock_next"][idx] if clock else None,
                                      b["clock"][idx] if clock else None)
            logp = dist.log_prob(b["actions"][idx]).sum(-1)
            ratio = (logp - b["logp"][idx]).exp()
            adv = b["advantages"][idx]
            adv = (adv - adv.mean()) / (adv.std() + 1e-8)
            pg = -torch.min(ratio * adv, ratio.clamp(1 - cfg.clip, 1 + cfg.clip) * adv).mean()
            v_loss = ((agent.value(obs, w) - b["returns"][idx]) ** 2).mean()
            ent = dist.entropy().sum(-1).mean()
            loss = pg + cfg.vf_coef * v_loss - cfg.ent_coef * ent
            if use_elbo:
                ne, kl, rc = agent.neg_elbo_from(obs, mu, logstd, mu_prev, b["has_prev"][idx], w,
                                                 cfg.sigma_o, b["clock"][idx] if clock else None)
                loss = loss + cfg.lam * ne.mean()
                with torch.no_grad():
                    stats["neg_elbo"] += float(ne.mean())
                    stats["kl"] += float(kl.sum() / b["has_prev"][idx].sum().clamp_min(1))
                    stats["recon"] += float(rc.mean())
            if decode:  # least squares of D(c_t, omega) on o_t
                d_loss = 0.5 * ((agent.decode_clock(b["clock"][idx], w) - obs) ** 2).sum(-1).mean()
                loss = loss + d_loss
                stats["decode_loss"] += float(d_loss.detach())
            if base:  # least squares of D_0(omega) on o_t (the gain form's baseline)
                loss = loss + 0.5 * ((agent.decode_omega(w) - obs) ** 2).sum(-1).mean()
            opt.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(own, cfg.max_grad_norm)
            for params in dec_params:
                torch.nn.utils.clip_grad_norm_(params, cfg.max_grad_norm)
            opt.step()
            with torch.no_grad():
                lr = logp - b["logp"][idx]
                stats["approx_kl"] += float(((lr.exp() - 1) - lr).mean())
                stats["clip_frac"] += float(((ratio - 1).abs() > cfg.clip).float().mean())
            stats["policy_loss"] += float(pg.detach())
            stats["value_loss"] += float(v_loss.detach())
            stats["entropy"] += float(ent.detach())
            count += 1
    out = {k: v / count for k, v in stats.items()}
    if not decode:
        out["decode_loss"] = float("nan")
    return out
