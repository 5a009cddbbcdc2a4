"""The one controller interface both families implement, and an open-loop sinusoid controller.

A controller is reset for an ``omega`` (rad/s) and a seed, then maps each observation to an action.  It says
which control mode the env must run in (``"torque"``: normalized torques in [-1, 1]; ``"position"``: joint
target angles in rad, tracked by PyBullet ``POSITION_CONTROL``) and with which env settings (``env_kwargs``),
and at which angular frequency its own oscillator actually runs for a commanded omega (``cycle_omega``).
Controllers must be picklable: the evaluator ships them to worker processes.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from cpgbench.errors import CpgbenchError, check_omega
from cpgbench.robots import CONTROL_DT, ROBOTS


@runtime_checkable
class Controller(Protocol):
    name: str
    env_id: str
    control: str

    def env_kwargs(self) -> dict:
        """Keyword arguments for :func:`cpgbench.envs.make_env` (control mode, gains, torque scale)."""

    def reset(self, omega: float, seed: int) -> None:
        """Start an episode at gait frequency parameter ``omega``."""

    def act(self, obs: np.ndarray) -> np.ndarray:
        """The action for this control step."""

    def cycle_omega(self, omega: float) -> float:
        """The angular frequency (rad/s) the controller's oscillator runs at for a commanded ``omega``."""

    def describe(self) -> dict:
        """JSON-able description (config and provenance) for reports."""


@dataclass(frozen=True)
class SinusoidConfig:
    env_id: str = "AntBulletEnv-v0"
    position_gain: float = 0.5
    velocity_gain: float = 1.0
    amplitude: tuple[float, ...] = ()  # per joint, rad; empty = the robot's default below
    offset: tuple[float, ...] = ()
    phase: tuple[float, ...] = ()


# Ant: hips swing +-0.35 rad; ankles bend with a quarter-period lag so the foot lifts in swing.  Legs (1, 3)
# in phase, (2, 4) in anti-phase (a trot; legs are 1 LF, 2 LH, 3 RH, 4 RF, see cpgbench.robots).
_ANT = dict(
    amplitude=(0.35, 0.35, 0.35, 0.35, 0.35, 0.35, 0.35, 0.35),
    offset=(0.0, 1.0, 0.0, -1.0, 0.0, -1.0, 0.0, 1.0),
    phase=(0.0, np.pi / 2, np.pi, 3 * np.pi / 2, np.pi, 3 * np.pi / 2, 0.0, np.pi / 2),
)
_CHEETAH = dict(
    amplitude=(0.5, 0.4, 0.3, 0.5, 0.4, 0.3),
    offset=(0.2, 0.0, 0.2, -0.2, 0.0, -1.0),
    phase=(0.0, np.pi / 2, np.pi, np.pi, 3 * np.pi / 2, 0.0),
)


class SinusoidController:
    """Open loop: joint target q_j(t) = offset_j + amplitude_j * sin(omega t + phase_j), position controlled.

    Its phase is known exactly (omega t), so its gait frequency is omega: ``cycle_omega(omega) == omega``.
    """

    control = "position"

    def __init__(self, config: SinusoidConfig | None = None):
        self.config = config or SinusoidConfig()
        if self.config.env_id not in ROBOTS:
            raise CpgbenchError(f"unknown env {self.config.env_id!r}; supported envs: {', '.join(ROBOTS)}")
        d = _ANT if self.config.env_id == "AntBulletEnv-v0" else _CHEETAH
        self.amplitude = np.array(self.config.amplitude or d["amplitude"])
        self.offset = np.array(self.config.offset or d["offset"])
        self.phase = np.array(self.config.phase or d["phase"])
        self.env_id = self.config.env_id
        self.name = "sinusoid"
        self.dt = CONTROL_DT
        self.omega = 10.0
        self.t = 0

    def env_kwargs(self) -> dict:
        return {"control": "position", "position_gain": self.config.position_gain,
                "velocity_gain": self.config.velocity_gain}

    def reset(self, omega: float, seed: int) -> None:
        self.omega = check_omega(omega)
        self.t = 0

    def act(self, obs: np.ndarray) -> np.ndarray:
        q = self.offset + self.amplitude * np.sin(self.omega * self.t * self.dt + self.phase)
        self.t += 1
        return q

    def cycle_omega(self, omega: float) -> float:
        return check_omega(omega)

    def describe(self) -> dict:
        return {"name": self.name, "config": asdict(self.config)}

