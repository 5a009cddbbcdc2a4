"""Networks of thesis Sec. 3.1 / 4.1, beside their equations.

- Representation model q(s_t | o_t, omega) (Eq. 3.2): diagonal Gaussian encoder, two tanh layers of 256,
  encoded dimension = observation dimension; decoder p(o_t | s_t, omega) of the same size.  CVAE: omega (scaled
  to [-1, 1] over the training range — raw 10..25 saturates tanh) goes through a tanh layer of width
  2 x obs_dim whose output is appended to the encoder's and to the decoder's input (one such layer each).
  VAE: no omega.
- Vector field: s_hat_{t+1} = s_t + dt * V_omega(s_t), Eq. 2.1 pair by pair, one Euler step of the env's
  control dt (:func:`cpgbench.oscillator.euler_step`, the project's own oscillator).
- Policy pi(a_t | s_t, s_hat_{t+1}) (Eq. 3.4): two tanh layers of 256, Gaussian with a state-independent
  log std (as in Stable-Baselines3; the thesis does not say).  The policy is fed the encoder *mean* mu_t as s_t
  (deterministic control path, identical in training and evaluation).  ``policy_input="phase"`` (clock recipe
  only) feeds (mu_t - c_t, c_{t+1}) instead: the same information less the clock's speed; ``"obs"`` feeds
  (o_t, mu_t, c_{t+1}): the normalized observation beside the pair; ``"obs-clock"`` feeds (o_t, c_{t+1}): the
  observation and the clock, the encoding reaching the policy only through the intrinsic reward.
- Value: two tanh layers of 64 on the normalized observation and the scaled omega (the value does not share
  the encoder; the thesis does not say).
- Clock decoder (the clock recipe's ``clock_decode`` term, issue 6): D(c_t, omega), two tanh layers of 256 on
  the clock's state and the scaled omega, predicting the normalized observation; fitted by least squares on each
  rollout, apart from the thesis's decoder p(o_t | s_t).  The term's gain form adds D_0(omega), the same layers
  on the scaled omega alone.
- MLP variant: a standard PPO actor-critic on the observation alone.
"""

from __future__ import annotations

import math

import torch
from torch import nn
from torch.distributions import Normal

from cpgbench.oscillator import euler_step

DECODER_PREFIXES = ("clock_decoder.", "omega_decoder.")  # the clock-decoding term's weights (Agent.decoders)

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
                 policy_input: str = "state", init_log_std: float = 0.0, clock_decoder: bool = False,
                 omega_decoder: bool = False):
        super().__init__()
        self.policy_input = policy_input
        self.variant, self.dt, self.form, self.r0 = variant, dt, form, r0
        self.omega_center, self.omega_half = omega_center, omega_half
        self.rep = RepresentationModel(obs_dim, variant == "cvae", hidden) if variant != "mlp" else None
        pin = obs_dim if self.rep is None else (3 if policy_input == "obs" else 2) * obs_dim  # o, s, c: obs_dim each
        vin = obs_dim if self.rep is None else obs_dim + 1
        self.policy = mlp([pin, hidden, hidden, act_dim], out_gain=0.01)
        self.log_std = nn.Parameter(torch.full((act_dim,), float(init_log_std)))
        self.value_net = mlp([vin, value_hidden, value_hidden, 1], out_gain=1.0)
        self.clock_decoder = mlp([obs_dim + 1, hidden, hidden, obs_dim], out_gain=1.0) if clock_decoder else None
        # the gain form's baseline D_0(omega): the observation predicted from omega alone (built after the rest)
        self.omega_decoder = mlp([1, hidden, hidden, obs_dim], out_gain=1.0) if omega_decoder else None

    def decoders(self) -> list[nn.Module]:
        """The clock-decoding term's decoders (fitted beside PPO, each with its own gradient clip)."""
        return [m for m in (self.clock_decoder, self.omega_decoder) if m is not None]

    def decode_omega(self, omega: torch.Tensor) -> torch.Tensor:
        """D_0(omega): the normalized observation predicted from omega alone (the gain form's baseline)."""
        return self.omega_decoder(self.scale_omega(omega))

    def decode_clock(self, clock: torch.Tensor, omega: torch.Tensor) -> torch.Tensor:
        """D(c_t, omega): the normalized observation predicted from the clock's state alone."""
        return self.clock_decoder(torch.cat([clock, self.scale_omega(omega)], -1))

    def scale_omega(self, omega: torch.Tensor) -> torch.Tensor:
        return (omega - self.omega_center) / self.omega_half

    def encode(self, obs: torch.Tensor, omega: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.rep.encode(obs, self.scale_omega(omega))

    def predict(self, s: torch.Tensor, omega: torch.Tensor) -> torch.Tensor:
        """s_hat_{t+1}: one Euler step of Eq. 2.1 from s_t (alpha = omega / 25)."""
        return euler_step(s, omega, self.dt, r0=self.r0, form=self.form)

    def input_from_mu(self, obs: torch.Tensor, mu: torch.Tensor | None, omega: torch.Tensor,
                      clock_next: torch.Tensor | None = None, clock: torch.Tensor | None = None) -> torch.Tensor:
        """The policy's input from an encoder mean: (s_t, s_hat_{t+1}), ``clock_next`` (the clock recipe)
        replacing the field's prediction; with ``policy_input="phase"``, (s_t - c_t, c_{t+1}) (``clock`` is
        c_t), with ``"obs"``, (o_t, s_t, c_{t+1}), with ``"obs-clock"``, (o_t, c_{t+1}); the observation itself
        for the MLP (``mu`` is ``None``)."""
        if self.rep is None:
            return obs
        nxt = self.predict(mu, omega) if clock_next is None else clock_next
        if self.policy_input == "phase":
            if clock is None or clock_next is None:
                raise ValueError("policy input 'phase' needs the clock state c_t and c_{t+1}")
            return torch.cat([mu - clock, nxt], -1)
        if self.policy_input == "obs":
            return torch.cat([obs, mu, nxt], -1)
        if self.policy_input == "obs-clock":
            return torch.cat([obs, nxt], -1)
        return torch.cat([mu, nxt], -1)

    def make_policy_input(self, obs: torch.Tensor, omega: torch.Tensor, clock_next: torch.Tensor | None = None,
                          clock: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor | None]:
        """The policy's input (:meth:`input_from_mu`), encoding ``obs``; and s_t (``None`` for the MLP)."""
        mu = None if self.rep is None else self.encode(obs, omega)[0]
        return self.input_from_mu(obs, mu, omega, clock_next, clock), mu

    def dist(self, obs: torch.Tensor, omega: torch.Tensor, clock_next: torch.Tensor | None = None,
             clock: torch.Tensor | None = None) -> tuple[Normal, torch.Tensor | None]:
        x, mu = self.make_policy_input(obs, omega, clock_next, clock)
        return self.dist_from_input(x), mu

    def dist_from_mu(self, obs: torch.Tensor, mu: torch.Tensor | None, omega: torch.Tensor,
                     clock_next: torch.Tensor | None = None, clock: torch.Tensor | None = None) -> Normal:
        """:meth:`dist` from an already computed encoder mean ``mu`` (``None`` for the MLP)."""
        return self.dist_from_input(self.input_from_mu(obs, mu, omega, clock_next, clock))

    def dist_from_input(self, x: torch.Tensor) -> Normal:
        return Normal(self.policy(x), self.log_std.exp().expand(x.shape[0], -1))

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
