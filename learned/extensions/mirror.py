"""The mirror-symmetry term (an extension): the Ant's policy mean made left-right mirror symmetric.

The Ant and its task are symmetric under the reflection y -> -y (the walk target lies on the x axis): a policy
without a built-in heading bias maps the mirror image of a state to the mirror image of its action.  The term is
OSU's mirror loss (Yu, Turk & Liu 2018; the "symmetry" extension of rsl_rl / Isaac Lab), on every PPO minibatch:

    L = coef * mean_batch || mu_pi(x_mirror) - M_a mu_pi(x) ||^2        (the sum over the action's dimensions)

with mu_pi the policy's mean (``agent.policy``), x the policy's input as the PPO update builds it, and x_mirror the
same built from the mirrored observation: (mirror_obs(n sigma + mu) - mu) / sigma clipped to +-10 for a normalized
observation n, with mu, sigma the observation normalizer's current statistics (:meth:`Extension.bind`), and for
the clock recipe the clock's c_{t+1} shifted by ``clock_shift`` (each (x, y) pair rotated by that angle: pi, half
a period, fits a trot, whose mirror image is itself half a period later).  The gradient reaches both sides (and,
through the encodings, the representation model), as in Yu et al.  The policy's state-independent log std is
not part of the term.

The maps (:func:`mirror_obs`, :func:`mirror_action`), derived from the simulator's model (tests/test_mirror.py
re-derives them and checks that the physics agrees):

- legs (action order 1 LF, 2 LH, 3 RH, 4 RF, :mod:`cpgbench.robots`): LF <-> RF, LH <-> RH;
- the hips turn about z: a reflection turns R_z(q) into R_z(-q), and the mirrored leg's hip turns about z too,
  so its angle is -q (limits [-0.70, 0.70] on every hip: the normalized position negates as well);
- the ankles turn about (-1, 1, 0) (legs 1, 3) and (1, 1, 0) (legs 2, 4): a reflection M turns R_n(q) into
  R_{-Mn}(q), and -Mn is the mirrored leg's ankle axis, so its angle is q (the mirrored ankles' limits agree:
  [0.52, 1.75] on legs 1 and 4, [-1.75, -0.52] on legs 2 and 3, so the normalized position keeps);
- the body-frame terms: sin(angle to the target), vy and roll negate; z - z0, cos(angle), vx, vz, pitch keep;
- the foot contacts (order of ``ANT.foot_names``: one foot per leg, in leg order) swap with the legs.

``mirror_obs(x)[i] = OBS_SIGN[i] * x[OBS_PERM[i]]`` and ``mirror_action(a)[i] = ACTION_SIGN[i] * a[ACTION_PERM[i]]``:
signed permutations, each its own inverse.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

from cpgbench.errors import CpgbenchError
from cpgbench.robots import ANT, BODY_TERMS
from learned.extensions.base import Extension

MIRROR_ENV = "AntBulletEnv-v0"
# the torque action (hip_1, ankle_1, ..., hip_4, ankle_4): leg 1 <-> 4, 2 <-> 3; hips negate, ankles keep
ACTION_PERM = (6, 7, 4, 5, 2, 3, 0, 1)
ACTION_SIGN = (-1.0, 1.0, -1.0, 1.0, -1.0, 1.0, -1.0, 1.0)
# the body terms [z - z0, sin(angle), cos(angle), 0.3 vx, 0.3 vy, 0.3 vz, roll, pitch]
_BODY_SIGN = (1.0, -1.0, 1.0, 1.0, -1.0, 1.0, -1.0, 1.0)
# the observation (cpgbench.robots.BODY_TERMS): the body terms, the 8 joints' (position, velocity) pairs, 4 contacts
_J, _C = ANT.joint_slice.start, ANT.contact_slice.start
OBS_PERM = (tuple(range(BODY_TERMS)) + tuple(_J + 2 * ACTION_PERM[i] + k for i in range(8) for k in (0, 1))
            + tuple(_C + ACTION_PERM[2 * leg] // 2 for leg in range(4)))
OBS_SIGN = _BODY_SIGN + tuple(ACTION_SIGN[i] for i in range(8) for _ in (0, 1)) + (1.0,) * 4


def signed_permutation(x, perm: tuple[int, ...], sign: tuple[float, ...]):
    """``sign[i] * x[..., perm[i]]`` for a numpy array (its float dtype kept) or a torch tensor."""
    if isinstance(x, torch.Tensor):
        return x[..., list(perm)] * torch.as_tensor(sign, dtype=x.dtype, device=x.device)
    x = np.asarray(x)
    dtype = x.dtype if np.issubdtype(x.dtype, np.floating) else np.float64
    return (x[..., list(perm)] * np.asarray(sign, dtype=dtype)).astype(dtype, copy=False)


def mirror_obs(raw_obs):
    """The mirror image (y -> -y) of the Ant's raw 28-dim observation (numpy or torch, any leading shape)."""
    return signed_permutation(raw_obs, OBS_PERM, OBS_SIGN)


def mirror_action(a):
    """The mirror image (y -> -y) of the Ant's 8-dim torque action (numpy or torch, any leading shape)."""
    return signed_permutation(a, ACTION_PERM, ACTION_SIGN)


def rotate_pairs(c: torch.Tensor, angle: float) -> torch.Tensor:
    """Each (x, y) pair (``c[..., 0::2]``, ``c[..., 1::2]``) rotated counter-clockwise by ``angle``: the clock
    moved ``angle`` ahead in its phase (the oscillators turn counter-clockwise)."""
    x, y = c[..., 0::2], c[..., 1::2]
    co, si = math.cos(angle), math.sin(angle)
    return torch.stack((co * x - si * y, si * x + co * y), dim=-1).flatten(-2)


@dataclass(frozen=True)
class MirrorConfig:
    coef: float = 1.0  # the term's coefficient
    clock_shift: float = math.pi  # the clock recipe: the phase shift (rad) of c_{t+1} in the mirrored input

    def __post_init__(self):
        if not (math.isfinite(self.coef) and self.coef > 0.0):
            raise CpgbenchError(f"mirror coefficient must be > 0, got {self.coef}")
        if not math.isfinite(self.clock_shift):
            raise CpgbenchError(f"mirror clock shift must be a finite angle (rad), got {self.clock_shift}")

    def check(self, cfg) -> None:
        """The term's needs in a training config (a :class:`learned.config.TrainConfig`)."""
        if cfg.env_id != MIRROR_ENV:
            raise CpgbenchError(f"a mirror term needs {MIRROR_ENV} (its left-right maps are the Ant's), "
                                f"got {cfg.env_id}")


class Mirror(Extension):
    columns = ("mirror_loss",)

    def __init__(self, cfg: MirrorConfig):
        self.cfg = cfg
        self.norm = None

    def bind(self, normalizer) -> None:
        self.norm = normalizer

    def mirror_normalized(self, obs: torch.Tensor) -> torch.Tensor:
        """The mirror image of normalized observations, at the normalizer's current statistics."""
        if self.norm is None:
            raise CpgbenchError("the mirror term needs the observation normalizer (Extension.bind)")
        rms, n = self.norm.obs_rms, self.norm
        mean = torch.as_tensor(rms.mean, dtype=obs.dtype)
        std = torch.as_tensor(np.sqrt(rms.var + n.eps), dtype=obs.dtype)
        return ((mirror_obs(obs * std + mean) - mean) / std).clamp(-n.clip, n.clip)

    def losses(self, agent, mb: dict[str, torch.Tensor]) -> tuple[list[torch.Tensor], dict]:
        obs, w, cn = mb["obs"], mb["omega"], mb.get("clock_next")
        b = len(obs)
        both_cn = None if cn is None else torch.cat([cn, rotate_pairs(cn, self.cfg.clock_shift)])
        # one pass over (x; x_mirror): encodings by the agent's own rule (Agent.policy_input), then the mean
        x, _ = agent.policy_input(torch.cat([obs, self.mirror_normalized(obs)]), torch.cat([w, w]), both_cn)
        mean = agent.policy(x)
        loss = self.cfg.coef * ((mean[b:] - mirror_action(mean[:b])) ** 2).sum(-1).mean()
        return [loss], {"mirror_loss": float(loss.detach())}
