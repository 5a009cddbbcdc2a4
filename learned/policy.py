"""A trained policy as a :class:`cpgbench.controllers.Controller`: deterministic mean action, any omega."""

from __future__ import annotations

import numpy as np
import torch

from cpgbench.envs import robot_spec
from cpgbench.errors import CpgbenchError, check_omega
from cpgbench.oscillator import cycle_frequency, euler_cycle
from cpgbench.robots import CONTROL_DT
from learned.checkpoint import build_agent, load_checkpoint
from learned.clock import SUBSTEPS, advance, project_to_cycle
from learned.normalize import Normalizer


class LearnedController:
    control = "torque"

    def __init__(self, path: str, env_id: str | None = None, variant: str | None = None,
                 torque_scale: float = 1.0, name: str | None = None):
        ck = load_checkpoint(path, env_id=env_id, variant=variant)
        self.cfg = ck["config_obj"]
        self.agent = build_agent(self.cfg)
        try:
            self.agent.load_state_dict(ck["model"])
        except (RuntimeError, TypeError, ValueError) as exc:  # missing, extra or misshapen weights
            raise CpgbenchError(f"{path}: its weights do not fit its config ({type(exc).__name__})") from None
        self.agent.eval()
        obs_dim = robot_spec(self.cfg.env_id).obs_dim
        self.norm = Normalizer(obs_dim, 1, self.cfg.gamma)
        try:
            self.norm.load(ck["normalizer"])
            fits = self.norm.obs_rms.mean.shape == self.norm.obs_rms.var.shape == (obs_dim,)
        except (KeyError, TypeError, ValueError):
            fits = False
        if not fits:
            raise CpgbenchError(f"{path}: its normalizer is damaged or not of {self.cfg.env_id}'s observation")
        self.env_id = self.cfg.env_id
        self.path = path
        self.provenance = ck.get("provenance", {})
        self.timesteps = ck.get("timesteps")
        self.torque_scale = torque_scale
        self.name = name or f"{self.cfg.variant}"
        self.omega = 10.0
        mlp = self.cfg.variant == "mlp"  # the MLP reference does not see omega
        self.trained_omegas = tuple(self.cfg.omegas) if self.cfg.omega_range is None and not mlp else ()
        self.last_state: np.ndarray | None = None
        self.encoder_omega: float | None = None  # see :meth:`condition_encoder_on`

    def condition_encoder_on(self, omega: float | None) -> None:
        """Diagnostic (clock recipe): feed the encoder this omega while the clock keeps running at the episode's
        own omega (``None``: the episode's omega, the normal controller); see
        :func:`learned.analysis.conditioning_swap`."""
        if omega is not None and self.cfg.policy_omega_fixed > 0:
            raise CpgbenchError(f"{self.path}: the policy's encoding is conditioned on a fixed omega "
                                f"({self.cfg.policy_omega_fixed:g}) already; a swap would only move its clock's start")
        if omega is not None and (self.cfg.recipe != "clock" or self.agent.rep is None):
            raise CpgbenchError(f"{self.path}: conditioning the encoder apart from the clock needs a clock-recipe "
                                f"representation model (this is {self.cfg.variant}, recipe {self.cfg.recipe})")
        self.encoder_omega = None if omega is None else check_omega(omega)

    def env_kwargs(self) -> dict:
        return {"control": "torque", "torque_scale": self.torque_scale}

    def reset(self, omega: float, seed: int) -> None:
        self.omega = check_omega(omega)
        self.last_state = None
        self.clock = None

    @torch.no_grad()
    def act(self, obs: np.ndarray) -> np.ndarray:
        o = torch.as_tensor(self.norm.obs(obs[None]), dtype=torch.float32)
        w = torch.tensor([[self.omega if self.encoder_omega is None else self.encoder_omega]], dtype=torch.float32)
        cn = None
        if self.cfg.recipe == "clock" and self.agent.rep is not None:
            if self.clock is None:
                mu0, _ = self.agent.encode(o, w)
                self.clock = project_to_cycle(mu0.numpy().astype(float), self.cfg.r0)
            self.clock = advance(self.clock, np.array([self.omega]), CONTROL_DT, self.cfg.oscillator, self.cfg.r0)
            cn = torch.as_tensor(self.clock, dtype=torch.float32)
        # s_t (the representation model's state, whose rotation the checks measure) is the encoding at the
        # episode's omega; the policy is given the encoding its training gave it (Agent.policy_encoding)
        x, mu = self.agent.policy_input(o, w, cn)
        self.last_state = None if mu is None else mu[0].numpy()
        return np.clip(self.agent.policy(x)[0].numpy(), -1.0, 1.0)  # as in training: the env's action box

    def encode(self, obs: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            o = torch.as_tensor(self.norm.obs(obs[None]), dtype=torch.float32)
            return self.agent.encode(o, torch.tensor([[self.omega]], dtype=torch.float32))[0][0].numpy()

    def cycle_omega(self, omega: float) -> float:
        if self.agent.rep is None:  # the MLP reference has no oscillator
            return float("nan")
        if self.cfg.recipe == "clock":  # the clock's own discrete map (10 sub-steps), ~ cycle_frequency
            return euler_cycle(omega, CONTROL_DT / SUBSTEPS, r0=self.cfg.r0, form=self.cfg.oscillator)[1]
        return cycle_frequency(omega, self.cfg.r0, self.cfg.oscillator)

    def in_training_range(self, omega: float) -> bool:
        if self.cfg.variant == "mlp":
            return True
        lo, hi = self.cfg.omega_bounds
        if self.cfg.omega_range is None and len(set(self.cfg.omegas)) == 1:
            return omega == self.cfg.omegas[0]
        return lo <= omega <= hi

    def describe(self) -> dict:
        return {"name": self.name, "file": self.path, "config": self.cfg.to_dict(), "timesteps": self.timesteps,
                "provenance": self.provenance}
