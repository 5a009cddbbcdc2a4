"""Networks of thesis Sec. 3.1 / 4.1, beside their equations.

- Representation model q(s_t | o_t, omega) (Eq. 3.2): diagonal Gaussian encoder, two tanh layers of 256,
  encoded dimension = observation dimension; decoder p(o_t | s_t, omega) of the same size.  CVAE: omega (scaled
  to [-1, 1] over the training range — raw 10..25 saturates tanh) goes through a tanh layer of width
  2 x obs_dim whose output is appended to the encoder's and to the decoder's input (one such layer each).
  VAE: no omega.
- Vector field: s_hat_{t+1} = s_t + dt * V_omega(s_t), Eq. 2.1 pair by pair, one Euler step of the env's
  control dt (:func:`cpgbench.oscillator.euler_step`, the project's own oscillator).
- Policy pi(a_t | s_t, s_hat_{t+1}) (Eq. 3.4): two tanh layers of 256, Gaussian with a state-independent
  log std, initially 0 (as in Stable-Baselines3; the thesis does not say).  The policy is fed the encoder *mean*
  mu_t as s_t (deterministic control path, identical in training and evaluation); the clock recipe feeds its
  clock's c_{t+1} as s_hat_{t+1}.  With a fixed policy omega W (CVAE, clock recipe) the policy's s_t is the
  encoding at W at every omega (:meth:`Agent.policy_encoding`).
- Value: two tanh layers of 64 on the normalized observation and the scaled omega (the value does not share
  the encoder; the thesis does not say).
- Extensions (:mod:`learned.extensions`) may attach modules of their own to the agent.
- MLP variant: a standard PPO actor-critic on the observation alone.
"""

from __future__ import annotations

import math

import torch
from torch import nn
from torch.distributions import Normal

from cpgbench.oscillator import euler_step

LOGSTD_MIN, LOGSTD_MAX = -6.0, 2.0


def mlp(sizes: list[int], out_gain: float) -> nn.Sequential:
    layers: list[nn.Module] = []
    for i in range(len(sizes) - 1):
        lin = nn.Linear(sizes[i], sizes[i + 1])
        last = i == len(sizes) - 2
        nn.init.orthogonal_(lin.weight, out_gain if last else math.sqrt(2))
        nn.init.zeros_(lin.bias)
        layers.append(lin)
        if not last:
            layers.append(nn.Tanh())
    return nn.Sequential(*layers)


class RepresentationModel(nn.Module):
    def __init__(self, obs_dim: int, conditional: bool, hidden: int = 256):
        super().__init__()
        self.conditional = conditional
        c = 2 * obs_dim if conditional else 0
        if conditional:
            self.enc_omega = nn.Sequential(nn.Linear(1, c), nn.Tanh())
            self.dec_omega = nn.Sequential(nn.Linear(1, c), nn.Tanh())
        self.encoder = mlp([obs_dim + c, hidden, hidden, 2 * obs_dim], out_gain=1.0)
        self.decoder = mlp([obs_dim + c, hidden, hidden, obs_dim], out_gain=1.0)
        self.obs_dim = obs_dim

    def encode(self, obs: torch.Tensor, w_scaled: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        x = torch.cat([obs, self.enc_omega(w_scaled)], -1) if self.conditional else obs
        out = self.encoder(x)
        mu, logstd = out[..., : self.obs_dim], out[..., self.obs_dim :]
        return mu, logstd.clamp(LOGSTD_MIN, LOGSTD_MAX)

    def decode(self, s: torch.Tensor, w_scaled: torch.Tensor) -> torch.Tensor:
        x = torch.cat([s, self.dec_omega(w_scaled)], -1) if self.conditional else s
        return self.decoder(x)


class Agent(nn.Module):
    """Representation model (optional) + policy + value, for one variant."""

    def __init__(self, obs_dim: int, act_dim: int, variant: str, dt: float, form: str, r0: float,
                 omega_center: float, omega_half: float, hidden: int = 256, value_hidden: int = 64,
                 policy_omega_fixed: float = 0.0):
        super().__init__()
        self.variant, self.dt, self.form, self.r0 = variant, dt, form, r0
        self.obs_dim, self.hidden = obs_dim, hidden
        self.omega_center, self.omega_half = omega_center, omega_half
        self.policy_omega_fixed = policy_omega_fixed
        self.rep = RepresentationModel(obs_dim, variant == "cvae", hidden) if variant != "mlp" else None
        pin = obs_dim if self.rep is None else 2 * obs_dim  # (s_t, s_hat_{t+1}): obs_dim each
        vin = obs_dim if self.rep is None else obs_dim + 1
        self.policy = mlp([pin, hidden, hidden, act_dim], out_gain=0.01)
        self.log_std = nn.Parameter(torch.zeros(act_dim))
        self.value_net = mlp([vin, value_hidden, value_hidden, 1], out_gain=1.0)

    def scale_omega(self, omega: torch.Tensor) -> torch.Tensor:
        return (omega - self.omega_center) / self.omega_half

    def encode(self, obs: torch.Tensor, omega: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.rep.encode(obs, self.scale_omega(omega))

    def predict(self, s: torch.Tensor, omega: torch.Tensor) -> torch.Tensor:
        """s_hat_{t+1}: one Euler step of Eq. 2.1 from s_t (alpha = omega / 25)."""
        return euler_step(s, omega, self.dt, r0=self.r0, form=self.form)

    def policy_encoding(self, obs: torch.Tensor, omega: torch.Tensor, mu: torch.Tensor | None) -> torch.Tensor | None:
        """The encoding the policy is given for ``obs`` at the episode's ``omega``, whose own encoding is ``mu``:
        ``mu`` itself, or with a fixed policy omega W (``policy_omega_fixed > 0``) the encoding at W, in training
        and evaluation alike.  The one place this rule lives (collection, the PPO update, the controller)."""
        if mu is None or self.policy_omega_fixed <= 0:
            return mu
        return self.encode(obs, torch.full_like(omega, self.policy_omega_fixed))[0]

    def input_from_mu(self, obs: torch.Tensor, mu: torch.Tensor | None, omega: torch.Tensor,
                      clock_next: torch.Tensor | None = None) -> torch.Tensor:
        """The policy's input from the encoding it is given, ``mu``: (s_t, s_hat_{t+1}), ``clock_next`` (the clock
        recipe's c_{t+1}) replacing the field's prediction; the observation itself for the MLP (``mu`` is
        ``None``)."""
        if self.rep is None:
            return obs
        nxt = self.predict(mu, omega) if clock_next is None else clock_next
        return torch.cat([mu, nxt], -1)

    def policy_input(self, obs: torch.Tensor, omega: torch.Tensor,
                     clock_next: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor | None]:
        """The policy's input for ``obs`` from scratch (:meth:`policy_encoding`, :meth:`input_from_mu`), and s_t,
        the encoding at ``omega`` (``None`` for the MLP)."""
        mu = None if self.rep is None else self.encode(obs, omega)[0]
        return self.input_from_mu(obs, self.policy_encoding(obs, omega, mu), omega, clock_next), mu

    def dist(self, obs: torch.Tensor, omega: torch.Tensor,
             clock_next: torch.Tensor | None = None) -> tuple[Normal, torch.Tensor | None]:
        x, mu = self.policy_input(obs, omega, clock_next)
        return self.dist_from_input(x), mu

    def dist_from_mu(self, obs: torch.Tensor, mu: torch.Tensor | None, omega: torch.Tensor,
                     clock_next: torch.Tensor | None = None) -> Normal:
        """The policy's distribution from the encoding it is given, ``mu`` (``None`` for the MLP)."""
        return self.dist_from_input(self.input_from_mu(obs, mu, omega, clock_next))

    def dist_from_input(self, x: torch.Tensor) -> Normal:
        # no argument validation: it checks every construction and log_prob (several tensor ops each, on every
        # collection step and minibatch); a non-finite action is refused by the env itself
        return Normal(self.policy(x), self.log_std.exp().expand(x.shape[0], -1), validate_args=False)

    def value(self, obs: torch.Tensor, omega: torch.Tensor) -> torch.Tensor:
        x = obs if self.rep is None else torch.cat([obs, self.scale_omega(omega)], -1)
        return self.value_net(x).squeeze(-1)

    def neg_elbo(self, obs, prev_obs, has_prev, omega, sigma_o: float) -> tuple[torch.Tensor, ...]:
        """Negative ELBO of Eq. 3.8 per sample, and its KL and reconstruction parts.

        KL(q(s_t | o_t) || N(s_hat_t, sigma_o^2 I)) with s_hat_t = euler_step(mu(o_{t-1})): the Markov prior of
        Eq. 3.7 built from the previous step's encoder *mean* (lower variance than a sample; gradients flow into
        both steps' encodings).  At an episode's first step there is no previous state and no prior: the KL
        is masked out (``has_prev = 0``), never taken across a reset.  The reconstruction term is the
        unit-variance Gaussian log-likelihood (up to a constant) of o_t decoded from a *sample* of q.
        """
        mu, logstd = self.encode(obs, omega)
        mu_prev, _ = self.encode(prev_obs, omega)
        return self.neg_elbo_from(obs, mu, logstd, mu_prev, has_prev, omega, sigma_o)

    def neg_elbo_from(self, obs, mu, logstd, mu_prev, has_prev, omega, sigma_o: float, prior_mean=None):
        """:meth:`neg_elbo` from already computed encodings (the PPO update shares them with the policy).
        ``prior_mean`` (the clock recipe: the clock state c_t) replaces euler_step(mu_prev)."""
        s_hat = self.predict(mu_prev, omega) if prior_mean is None else prior_mean
        var = (2 * logstd).exp()
        kl = (math.log(sigma_o) - logstd + (var + (mu - s_hat) ** 2) / (2 * sigma_o**2) - 0.5).sum(-1)
        kl = kl * has_prev
        s = mu + logstd.exp() * torch.randn_like(mu)
        recon = 0.5 * ((self.rep.decode(s, self.scale_omega(omega)) - obs) ** 2).sum(-1)
        return kl + recon, kl, recon
