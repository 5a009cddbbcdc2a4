"""Per-robot facts the rest of the project needs: joints, limits, motor torques, limbs, leg layout.

Limits and torques are read from the stock env (see :func:`cpgbench.envs.make_env`); the static facts here
are what the gait metric and the CPG need to know about each robot.

Ant leg layout, checked against the joint positions at reset (walk target is +x, left is +y): the feet named
``front_left_foot`` (leg 1, hip at (+, +)) and ``right_back_foot`` (leg 4, hip at (+, -)) are the *front*
legs; ``front_right_foot`` (leg 2, (-, +)) and ``left_back_foot`` (leg 3, (-, -)) are the hind legs.  So the
legs are 1 = LF, 2 = LH, 3 = RH, 4 = RF, and the trot diagonals are (1, 3) and (2, 4).
:func:`tests.test_envs` re-derives this from the simulator.
"""

from __future__ import annotations

from dataclasses import dataclass

# the control step of both robots (s): the stock env's 4 physics sub-steps of 0.004125 s per action
CONTROL_DT = 0.0165
# the stock observation of both robots: these body terms [z - z0, sin(angle), cos(angle), 0.3 vx, 0.3 vy, 0.3 vz,
# roll, pitch], then (normalized position, 0.1 velocity) per joint in action order, then a contact flag per foot
BODY_TERMS = 8


@dataclass(frozen=True)
class RobotSpec:
    env_id: str
    obs_dim: int
    action_dim: int
    joint_names: tuple[str, ...]
    foot_names: tuple[str, ...]  # the contacts the stock env tracks, in its order
    limb_names: tuple[str, ...]  # the contacts the gait metric counts touchdowns of
    power: float
    power_coef: tuple[float, ...]

    def __post_init__(self):
        if self.obs_dim != BODY_TERMS + 2 * self.action_dim + len(self.foot_names):
            raise ValueError(f"{self.env_id}: obs_dim {self.obs_dim} is not the stock observation's layout")

    @property
    def joint_slice(self) -> slice:
        """The joints' (position, velocity) pairs in the observation."""
        return slice(BODY_TERMS, BODY_TERMS + 2 * self.action_dim)

    @property
    def joint_position_slice(self) -> slice:
        """The joints' normalized positions (in [-1, 1] between the limits) in the observation, in action order."""
        return slice(BODY_TERMS, BODY_TERMS + 2 * self.action_dim, 2)

    @property
    def contact_slice(self) -> slice:
        """The feet's contact flags in the observation (the previous step's), in ``foot_names``' order."""
        return slice(BODY_TERMS + 2 * self.action_dim, self.obs_dim)

    @property
    def max_torque(self) -> tuple[float, ...]:
        """The motor's maximum torque (N*m) per joint: power * power_coef, as the stock env applies it."""
        return tuple(self.power * c for c in self.power_coef)

    @property
    def limb_index(self) -> tuple[int, ...]:
        return tuple(self.foot_names.index(n) for n in self.limb_names)


ANT = RobotSpec(
    env_id="AntBulletEnv-v0",
    obs_dim=28,
    action_dim=8,
    joint_names=("hip_1", "ankle_1", "hip_2", "ankle_2", "hip_3", "ankle_3", "hip_4", "ankle_4"),
    foot_names=("front_left_foot", "front_right_foot", "left_back_foot", "right_back_foot"),
    limb_names=("front_left_foot", "front_right_foot", "left_back_foot", "right_back_foot"),
    power=2.5,
    power_coef=(100.0,) * 8,
)

HALF_CHEETAH = RobotSpec(
    env_id="HalfCheetahBulletEnv-v0",
    obs_dim=26,
    action_dim=6,
    joint_names=("bthigh", "bshin", "bfoot", "fthigh", "fshin", "ffoot"),
    foot_names=("ffoot", "fshin", "fthigh", "bfoot", "bshin", "bthigh"),
    limb_names=("ffoot", "bfoot"),
    power=0.90,
    power_coef=(120.0, 90.0, 60.0, 140.0, 60.0, 30.0),
)

ROBOTS: dict[str, RobotSpec] = {r.env_id: r for r in (ANT, HALF_CHEETAH)}

# Ant legs in action order (leg k drives hip_k, ankle_k), by where they are: 1 LF, 2 LH, 3 RH, 4 RF.
ANT_LEG_POSITIONS = ("LF", "LH", "RH", "RF")
