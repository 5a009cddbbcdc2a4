"""The phase-lock term (an extension of the ``clock`` recipe): pays the share of the joints' motion that turns at
the clock's frequency.

A gait locked to another stride (measured on HalfCheetah: a ~17 rad/s stride where the clock turns at 22.9 rad/s,
research/halfcheetah/seeds) is paid by the progress reward about as well as one at the clock's cycle, and the
tracking and clock-decoding terms are met by an encoder that reads the clock from a small part of the motion.
This term is met only by the joints themselves.  Per env, over the running episode, exponential moving averages
with time constant ``tau`` (s) demodulate each joint's normalized position q_j at the clock's phase phi (the first
(x, y) pair of c_{t+1}; a constant phase offset does not change the share):

    Z_j = <q_j e^{-i phi}> - <q_j> <e^{-i phi}>,   v_j = <q_j^2> - <q_j>^2     (<.>: the bias-corrected average)
    share = 2 sum_j |Z_j|^2 / (sum_j v_j + J * MOTION_FLOOR)  in [0, 1]

and each step pays ``coef * ramp * share`` once the episode has run ``tau`` (one time constant; 0 before); from the
first rollout at or past ``until`` (a fraction of the run; 1, the default, is never) ``then`` replaces ``coef``.  Joints
moving as A cos(phi + theta_j) have share (A^2 / 2) / (A^2 / 2 + MOTION_FLOOR) (0.91 at A = 1); a stride at
another frequency w' beats against the clock, and once the averages are a few ``tau`` old its share falls by
1 / (1 + ((w - w') tau)^2) (at tau = 1 s: 0.03 for 17 against 22.9 rad/s; more early in an episode, and a stride
whose harmonic falls on w keeps that harmonic's share); standing still, or a tremor below the motion floor, pays
~0.  The averages restart with each episode and at every re-seeding of the envs (:meth:`Extension.reset`), so an
exact resume stays exact.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cpgbench.envs import robot_spec
from cpgbench.errors import CpgbenchError
from cpgbench.robots import CONTROL_DT
from learned.extensions.base import Extension, Step

MOTION_FLOOR = 0.05  # per joint, in normalized-position variance: motion below it is not paid for
SIGNALS = ("joints", "feet")  # what is demodulated: the joints' positions, or the feet's contacts (see PhaseLock)


@dataclass(frozen=True)
class PhaseLockConfig:
    coef: float = 1.0  # the term's coefficient (times the intrinsic term's ramp weight)
    tau: float = 1.0  # the moving averages' time constant (s)
    signal: str = "joints"  # one of SIGNALS
    until: float = 1.0  # the fraction of the run that pays ``coef``: from the first rollout at or past it, ``then``
    then: float = 0.0  # the coefficient after ``until`` (0: the share is still logged, and paid nothing)

    def __post_init__(self):
        if not (math.isfinite(self.coef) and self.coef > 0.0):
            raise CpgbenchError(f"phase lock coefficient must be > 0, got {self.coef}")
        if not (math.isfinite(self.tau) and self.tau >= CONTROL_DT):
            raise CpgbenchError(f"phase lock time constant must be >= one control step ({CONTROL_DT} s), "
                                f"got {self.tau}")
        if self.signal not in SIGNALS:
            raise CpgbenchError(f"phase lock signal must be one of {', '.join(SIGNALS)}, got {self.signal!r}")
        if not (math.isfinite(self.until) and 0.0 < self.until <= 1.0):
            raise CpgbenchError(f"phase lock until (--phase-lock-until) must be in (0, 1], got {self.until}")
        if not (math.isfinite(self.then) and self.then >= 0.0):
            raise CpgbenchError(f"phase lock then (--phase-lock-then) must be >= 0, got {self.then}")

    def coef_at(self, progress: float) -> float:
        """The coefficient of a rollout that begins at ``progress`` (a fraction of the run)."""
        return self.coef if progress < self.until else self.then

    def check(self, cfg) -> None:
        """The term's needs in a training config (a :class:`learned.config.TrainConfig`)."""
        if cfg.recipe != "clock" or cfg.variant == "mlp":
            raise CpgbenchError("a phase-lock term needs the clock recipe and a representation model")
        if cfg.beta <= 0:
            raise CpgbenchError("a phase-lock term is paid beside the intrinsic term: it needs beta > 0")


class PhaseLockAverages:
    """The moving averages of one batch of episodes, step by step (the term's state, one row per env)."""

    def __init__(self, n_envs: int, n_joints: int, tau: float, dt: float = CONTROL_DT):
        self.alpha = dt / tau
        self.warm = int(math.ceil(tau / dt))
        self.n_joints = n_joints
        n, j = n_envs, n_joints
        self.w, self.steps = np.zeros(n), np.zeros(n, dtype=int)  # the averages' total weight; steps averaged
        self.q, self.q2, self.z = np.zeros((n, j)), np.zeros((n, j)), np.zeros((n, j), dtype=complex)
        self.e = np.zeros(n, dtype=complex)

    def reset(self, which: np.ndarray) -> None:
        """Restart the averages of the envs where ``which`` is true (an episode begins there)."""
        for a in (self.w, self.steps, self.q, self.q2, self.z, self.e):
            a[which] = 0

    def update(self, q: np.ndarray, phase: np.ndarray) -> np.ndarray:
        """Add one step (joint positions (N, J), clock phase (N,)); returns each env's share (0 until warm)."""
        a, e = self.alpha, np.exp(-1j * phase)
        self.w += a * (1.0 - self.w)
        self.q += a * (q - self.q)
        self.q2 += a * (q * q - self.q2)
        self.z += a * (q * e[:, None] - self.z)
        self.e += a * (e - self.e)
        self.steps += 1
        w = self.w[:, None]
        mean = self.q / w
        var = np.maximum(self.q2 / w - mean**2, 0.0).sum(-1)
        z = self.z / w - mean * (self.e / self.w)[:, None]
        share = np.clip(2.0 * (np.abs(z) ** 2).sum(-1) / (var + self.n_joints * MOTION_FLOOR), 0.0, 1.0)
        return np.where(self.steps >= self.warm, share, 0.0)


class PhaseLock(Extension):
    """The term on ``signal``: ``joints``, the joints' normalized positions; ``feet``, the normalized contact flags
    of the limbs the gait metric counts (``RobotSpec.limb_names``: a stride at the clock's frequency is a
    touchdown of each once per cycle, the stride frequency the checks measure)."""

    columns = ("phase_share",)

    def __init__(self, cfg: PhaseLockConfig, env_id: str):
        self.cfg = cfg
        robot = robot_spec(env_id)
        if cfg.signal == "joints":
            self.columns_read = np.arange(robot.obs_dim)[robot.joint_position_slice]
        else:
            self.columns_read = np.arange(robot.obs_dim)[robot.contact_slice][list(robot.limb_index)]
        self.avg: PhaseLockAverages | None = None
        self._share_sum = 0.0

    def reset(self, num_envs: int) -> None:
        self.avg = PhaseLockAverages(num_envs, len(self.columns_read), self.cfg.tau)

    def reward(self, agent, step: Step) -> np.ndarray:
        if self.avg is None:
            raise CpgbenchError("the phase-lock term needs Extension.reset before the first step")
        c = step.clock_next.numpy()
        q = np.asarray(step.next_obs)[..., self.columns_read]
        share = self.avg.update(q, np.arctan2(c[:, 1], c[:, 0]))
        self.avg.reset(step.done)
        self._share_sum += float(share.mean())
        return self.cfg.coef_at(step.progress) * step.weight * share

    def rollout_log(self, n_steps: int) -> dict[str, float]:
        out = {"phase_share": self._share_sum / n_steps}
        self._share_sum = 0.0
        return out
