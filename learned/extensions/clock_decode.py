"""The clock-decoding term (an extension of the ``clock`` recipe), in its gain form.

Two decoders of the normalized observation are fitted by least squares on every rollout, beside PPO: D(c_t, omega)
from the clock's state and omega (the HMM's p(o_t | c_t), beside the representation model's p(o_t | s_t)), and
D_0(omega) from omega alone (per omega, the observation's mean).  Each step then pays

    + coef * ramp * (e_0 - e_c),    e = min(mean_j (o_{t+1,j} - D(.)_j)^2, DECODE_CLIP)

with e_c the clock decoder's capped error and e_0 the omega decoder's: the part of the observation's variance that
the clock's phase explains beyond omega.  It is 0 for standing still (a constant observation is decoded exactly by
both) and for a gait the clock does not explain, and pays only for motion that follows the clock's phase.  Why:
the tracking term alone is met by the encoder, which can turn with the clock from a small part of the motion
(measured: 6-46 % of the action power at the cycle for runs that walk with one gait, 62-82 % for runs that
modulate, scripts/spectrum.py); this term is met only by the motion itself.  Paying the clock decoder's error
alone (without D_0) is met by standing still, and stopped runs trained with it from walking.

Both decoders are two tanh layers of ``hidden`` units; their weights are the agent's ``clock_decoder.*`` and
``omega_decoder.*``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

from cpgbench.errors import CpgbenchError
from learned.extensions.base import Extension, Step
from learned.model import mlp

DECODE_CLIP = 4.0  # the per-step error is capped here (normalized observation, per dimension)


@dataclass(frozen=True)
class ClockDecodeConfig:
    coef: float = 1.0  # the term's coefficient (times the intrinsic term's ramp weight)

    def __post_init__(self):
        if not (math.isfinite(self.coef) and self.coef > 0.0):
            raise CpgbenchError(f"clock decode coefficient must be > 0, got {self.coef}")

    def check(self, cfg) -> None:
        """The term's needs in a training config (a :class:`learned.config.TrainConfig`)."""
        if cfg.recipe != "clock" or cfg.variant == "mlp":
            raise CpgbenchError("a clock-decoding term needs the clock recipe and a representation model")
        if cfg.beta <= 0:
            raise CpgbenchError("a clock-decoding term is paid beside the intrinsic term: it needs beta > 0")


def decode_error(pred: np.ndarray, target: np.ndarray) -> np.ndarray:
    """A decoder's error per env: the mean squared error over the observation's dimensions, capped at
    :data:`DECODE_CLIP` (an untrained decoder cannot swamp the reward)."""
    return np.minimum(((np.asarray(pred) - np.asarray(target)) ** 2).mean(-1), DECODE_CLIP)


def decode_gain(pred: np.ndarray, base: np.ndarray, target: np.ndarray) -> np.ndarray:
    """The term per env: the omega decoder's capped error less the clock decoder's (each :func:`decode_error`,
    so within +-:data:`DECODE_CLIP`)."""
    return decode_error(base, target) - decode_error(pred, target)


def decode_clock(agent, clock: torch.Tensor, omega: torch.Tensor) -> torch.Tensor:
    """D(c_t, omega): the normalized observation predicted from the clock's state and omega."""
    return agent.clock_decoder(torch.cat([clock, agent.scale_omega(omega)], -1))


def decode_omega(agent, omega: torch.Tensor) -> torch.Tensor:
    """D_0(omega): the normalized observation predicted from omega alone."""
    return agent.omega_decoder(agent.scale_omega(omega))


class ClockDecode(Extension):
    module_names = ("clock_decoder", "omega_decoder")
    columns = ("decode_error", "decode_loss", "decode_base_error")

    def __init__(self, cfg: ClockDecodeConfig):
        self.cfg = cfg
        self._error_sum, self._base_sum = 0.0, 0.0

    def attach(self, agent) -> None:
        d, h = agent.obs_dim, agent.hidden
        agent.clock_decoder = mlp([d + 1, h, h, d], out_gain=1.0)
        agent.omega_decoder = mlp([1, h, h, d], out_gain=1.0)

    def reward(self, agent, step: Step) -> np.ndarray:
        pred = decode_clock(agent, step.clock_next, step.omega).numpy()
        error = decode_error(pred, step.next_obs)
        gain = decode_gain(pred, decode_omega(agent, step.omega).numpy(), step.next_obs)
        self._error_sum += float(error.mean())
        self._base_sum += float((gain + error).mean())  # the omega decoder's error, e_0 = gain + e_c
        return self.cfg.coef * step.weight * gain

    def rollout_log(self, n_steps: int) -> dict[str, float]:
        out = {"decode_error": self._error_sum / n_steps, "decode_base_error": self._base_sum / n_steps}
        self._error_sum, self._base_sum = 0.0, 0.0
        return out

    def losses(self, agent, mb: dict[str, torch.Tensor]) -> tuple[list[torch.Tensor], dict]:
        obs, w = mb["obs"], mb["omega"]
        clock_loss = 0.5 * ((decode_clock(agent, mb["clock"], w) - obs) ** 2).sum(-1).mean()
        base_loss = 0.5 * ((decode_omega(agent, w) - obs) ** 2).sum(-1).mean()
        return [clock_loss, base_loss], {"decode_loss": float(clock_loss.detach())}
