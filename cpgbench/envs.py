"""Instrumented, fast PyBullet locomotion envs: ``make_env("AntBulletEnv-v0")``.

:class:`LocomotionEnv` wraps the stock ``pybullet-envs-gymnasium`` env.  Reset is the stock reset (same robot,
same randomization, same physics settings); the step is re-implemented on the same simulation with the
per-step state read in a handful of batched PyBullet calls (``getJointStates``, ``getLinkStates``, one
``getContactPoints``) instead of the stock per-part Python objects, and with the same observation and reward
(``tests/test_envs.py`` checks them against the stock step over full episodes).  ``fast=False`` runs the
stock step instead and adds the same instrumentation on top (for the equivalence test and the benchmark).

Every step's ``info`` carries, by name:

- ``alive``, ``progress``, ``electricity``, ``joints_at_limit``: the stock reward terms (their sum is the reward);
- ``contacts``: foot contacts of *this* step (the stock observation carries the previous step's);
- ``torque``: the joint torques the simulator applied (N*m).  In position mode, ``getJointStates``' applied
  motor torque; in torque mode PyBullet applies the commanded torque exactly and ``getJointStates`` reports 0
  for ``TORQUE_CONTROL``, so it is the commanded ``torque_scale * max_torque * clip(a, -1, 1)``;
- ``joint_vel`` (rad/s) and ``joint_pos`` (rad); ``x`` and ``vx``: the torso's x position and world x velocity.

``target_angle`` (a training randomization): the stock walk target lies 1 km straight ahead (+x), so a policy
never has to steer; with ``target_angle > 0`` each reset moves it to a direction drawn from
U(-target_angle, target_angle) rad, and the observation's angle to the target and the progress term follow it.

Control modes and their action spaces:

- ``control="torque"`` (the stock action): ``action_space`` is the stock Box(-1, 1); the torque applied is
  ``torque_scale * max_torque * clip(a, -1, 1)``, clipped to the force limit ``torque_limit * max_torque``
  (``torque_limit`` defaults to ``torque_scale``: the stock actuator made stronger or weaker as a whole; a fixed
  ``torque_limit=1`` scales the actuator's strength under the stock limit, as the gain study does).
- ``control="position"``: the action is the joint target angles in rad, and ``action_space`` says so: it is
  Box(joint_lower, joint_upper), the joints' limits as PyBullet reads them from the robot's MJCF model (Ant
  hips [-0.70, 0.70], ankles [0.52, 1.75] or [-1.75, -0.52]; HalfCheetah's ``ffoot`` [-3.1, -0.3], ...), so
  that ``gymnasium.wrappers.ClipAction`` and ``action_space.sample()`` act on the same numbers the env does.
  The env itself clips every target to those limits (a controller may ask for more; the stock CPG's targets
  do), so clipping with ``ClipAction`` first changes nothing.  The targets are tracked by PyBullet's
  ``POSITION_CONTROL`` with ``positionGains=position_gain``, ``velocityGains=velocity_gain`` and the force
  limit ``torque_limit * max_torque``; PyBullet applies it at each of the 4 physics sub-steps.  In position
  mode the stock electricity term is computed from the *applied* torque normalized by the maximum torque, the
  quantity that plays the role of the stock's action there.

``observation_space`` is Box(-5, 5): the stock state is clipped to that range (by the stock step and by the
fast step alike).

Rendering: ``render_mode="rgb_array"`` makes :meth:`LocomotionEnv.render` return an HxWx3 ``uint8`` frame
drawn by PyBullet's CPU renderer (``ER_TINY_RENDERER``, which works in the headless ``DIRECT`` connection the
env runs in), from a camera that follows the torso (its position is read at every frame).  Rendering reads the
simulation and never changes it: a rendered episode is the same episode.  ``import cpgbench`` registers the
envs with gymnasium as ``cpgbench/AntBulletEnv-v0`` and ``cpgbench/HalfCheetahBulletEnv-v0`` (1000 steps), with
:class:`LocomotionEnv`'s arguments as ``gymnasium.make`` keyword arguments.
"""

from __future__ import annotations

import contextlib
import functools
import importlib
import math
import os
import sys

import gymnasium
import numpy as np
import pybullet
import pybullet_data

from cpgbench.errors import CpgbenchError
from cpgbench.robots import CONTROL_DT, ROBOTS, RobotSpec

SUPPORTED_ENVS = tuple(ROBOTS)
CONTROL_MODES = ("torque", "position")
MAX_EPISODE_STEPS = 1000
RENDER_MODES = ("rgb_array",)
REWARD_TERMS = ("alive", "progress", "electricity", "joints_at_limit")
_ENTRY_POINTS = {
    "AntBulletEnv-v0": "pybullet_envs_gymnasium.gym_locomotion_envs:AntBulletEnv",
    "HalfCheetahBulletEnv-v0": "pybullet_envs_gymnasium.gym_locomotion_envs:HalfCheetahBulletEnv",
}
_MJCF = {"AntBulletEnv-v0": "ant.xml", "HalfCheetahBulletEnv-v0": "half_cheetah.xml"}  # the stock robots' models


def robot_spec(env_id: str) -> RobotSpec:
    """The :class:`RobotSpec` of a supported env, or a one-line error listing the supported ones."""
    if env_id not in ROBOTS:
        raise CpgbenchError(f"unknown env {env_id!r}; supported envs: {', '.join(SUPPORTED_ENVS)}")
    return ROBOTS[env_id]


@functools.cache
def joint_limits(env_id: str) -> tuple[np.ndarray, np.ndarray]:
    """(lower, upper) joint limits in rad, in action order, as PyBullet reads them from the stock robot's MJCF
    model (loaded once per process into a throwaway ``DIRECT`` client: the env's own simulation is built only
    at its first reset, after its action space must be known).  Read-only arrays."""
    spec = robot_spec(env_id)
    with _quiet_stdout():
        client = pybullet.connect(pybullet.DIRECT)
    try:
        bodies = pybullet.loadMJCF(os.path.join(pybullet_data.getDataPath(), "mjcf", _MJCF[env_id]),
                                   physicsClientId=client)
        found = {}
        for b in bodies:
            for j in range(pybullet.getNumJoints(b, physicsClientId=client)):
                info = pybullet.getJointInfo(b, j, physicsClientId=client)
                found[info[1].decode("utf8")] = (info[8], info[9])
    finally:
        pybullet.disconnect(client)
    missing = [n for n in spec.joint_names if n not in found]
    if missing:  # pragma: no cover - a changed robot model
        raise CpgbenchError(f"{env_id}: joints {missing} are not in {_MJCF[env_id]}")
    lower = np.array([found[n][0] for n in spec.joint_names])
    upper = np.array([found[n][1] for n in spec.joint_names])
    lower.flags.writeable = upper.flags.writeable = False
    return lower, upper


def action_space(env_id: str, control: str) -> gymnasium.spaces.Box:
    """The action space of ``control`` mode: Box(-1, 1) (torque) or the joint limits in rad (position)."""
    n = robot_spec(env_id).action_dim
    if control == "position":
        lower, upper = joint_limits(env_id)
        # the limits are float32 numbers (PyBullet stores them so): the float32 Box holds them exactly
        return gymnasium.spaces.Box(lower.astype(np.float32), upper.astype(np.float32), dtype=np.float32)
    return gymnasium.spaces.Box(-1.0, 1.0, (n,), dtype=np.float32)


@contextlib.contextmanager
def _quiet_stdout():
    try:
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):
        yield
        return
    sys.stdout.flush()
    saved, devnull = os.dup(fd), os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, fd)
    try:
        yield
    finally:
        os.dup2(saved, fd)
        os.close(saved)
        os.close(devnull)


class _Raw:
    """The pybullet functions the hot path uses, bound to one physics client (no BulletClient indirection)."""

    _NAMES = ("getJointStates", "getLinkStates", "getBasePositionAndOrientation", "getBaseVelocity",
              "getContactPoints", "setJointMotorControlArray", "stepSimulation", "getEulerFromQuaternion",
              "getDynamicsInfo", "getNumJoints")

    def __init__(self, client: int):
        for n in self._NAMES:
            setattr(self, n, functools.partial(getattr(pybullet, n), physicsClientId=client))


def _stock_env(env_id: str):
    module, cls = _ENTRY_POINTS[env_id].split(":")
    return getattr(importlib.import_module(module), cls)()


class LocomotionEnv(gymnasium.Env):
    """One PyBullet locomotion robot with a fast, instrumented step (see the module docstring)."""

    metadata = {"render_modes": list(RENDER_MODES), "render_fps": round(1 / CONTROL_DT)}
    # the torso-following camera: image size (pixels), distance (m), yaw and pitch (deg); yaw 0 looks along +y,
    # so the robot walks (+x) to the right of the frame
    render_width, render_height = 320, 240
    camera_distance, camera_yaw, camera_pitch = 2.5, 0.0, -20.0

    def __init__(
        self,
        env_id: str,
        control: str = "torque",
        position_gain: float = 0.5,
        velocity_gain: float = 1.0,
        torque_scale: float = 1.0,
        fast: bool = True,
        target_angle: float = 0.0,
        render_mode: str | None = None,
        torque_limit: float | None = None,
    ):
        self.spec_robot = robot_spec(env_id)
        if control not in CONTROL_MODES:
            raise CpgbenchError(f"unknown control mode {control!r}; choose one of {', '.join(CONTROL_MODES)}")
        for name, val in (("position_gain", position_gain), ("velocity_gain", velocity_gain)):
            if not np.isfinite(val) or val < 0:
                raise CpgbenchError(f"{name} must be a finite number >= 0, got {val!r}")
        if not np.isfinite(torque_scale) or torque_scale <= 0:
            raise CpgbenchError(f"torque_scale must be a finite number > 0, got {torque_scale!r}")
        torque_limit = torque_scale if torque_limit is None else torque_limit
        if not np.isfinite(torque_limit) or torque_limit <= 0:
            raise CpgbenchError(f"torque_limit must be a finite number > 0, got {torque_limit!r}")
        if not np.isfinite(target_angle) or not 0.0 <= target_angle <= math.pi:
            raise CpgbenchError(f"target_angle must lie in [0, pi] rad, got {target_angle!r}")
        if control == "position" and not fast:
            raise CpgbenchError("control='position' needs the fast step (fast=True)")
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise CpgbenchError(f"unknown render_mode {render_mode!r}; supported: {', '.join(RENDER_MODES)} or None")
        self.render_mode = render_mode
        self.env_id = env_id
        self.control = control
        self.position_gain = float(position_gain)
        self.velocity_gain = float(velocity_gain)
        self.torque_scale = float(torque_scale)
        self.torque_limit = float(torque_limit)
        self.fast = fast
        self.target_angle = float(target_angle)
        self.stock = _stock_env(env_id)
        self.observation_space = gymnasium.spaces.Box(-5.0, 5.0, self.stock.observation_space.shape, np.float32)
        self.action_space = action_space(env_id, control)
        self.dt = CONTROL_DT
        self._cached = False

    # ------------------------------------------------------------------ reset
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if self.target_angle > 0.0:
            self._place_target()
        if not self._cached:
            with _quiet_stdout():  # PyBullet's C code prints "argv[0]=" on every connect
                obs, _ = self.stock.reset(seed=seed)
        else:
            obs, _ = self.stock.reset(seed=seed)
        if not self._cached:
            self._cache_ids()
        r = self.stock.robot
        self._potential = float(self.stock.potential)
        self._initial_z = r.initial_z
        self._feet = np.zeros(len(self.spec_robot.foot_names), dtype=np.float32)
        self.dt = float(self.stock.scene.dt)
        js = self._p.getJointStates(self._body, self._jidx)
        self._info0 = {
            **{k: 0.0 for k in REWARD_TERMS},
            "contacts": self._feet.copy(),
            "torque": np.zeros(len(self._jidx)),
            "joint_vel": np.array([s[1] for s in js]),
            "joint_pos": np.array([s[0] for s in js]),
            "x": float(r.body_real_xyz[0]), "y": float(r.body_real_xyz[1]),
            "yaw": float(r.robot_body.pose().rpy()[2]),
            "vx": 0.0,
        }
        return obs, {k: v.copy() if isinstance(v, np.ndarray) else v for k, v in self._info0.items()}

    def _place_target(self) -> None:
        """Move the walk target (1 km away) to a direction drawn from U(-target_angle, target_angle) rad, before
        the stock reset: its own state computation then gives the observation's angle and the potential for it."""
        st = self.stock
        theta = float(self.np_random.uniform(-self.target_angle, self.target_angle))
        st.walk_target_x = st.robot.walk_target_x = 1e3 * math.cos(theta)
        st.walk_target_y = st.robot.walk_target_y = 1e3 * math.sin(theta)

    def _cache_ids(self) -> None:
        st, r = self.stock, self.stock.robot
        self._p = _Raw(st._p._client)  # raw pybullet calls: BulletClient.__getattr__ costs ~5 us a call
        self._body = r.robot_body.bodies[r.robot_body.bodyIndex]
        joints = r.ordered_joints
        names = tuple(j.joint_name for j in joints)
        if names != self.spec_robot.joint_names:
            raise CpgbenchError(f"{self.env_id}: joint order {names} differs from {self.spec_robot.joint_names}")
        self._jidx = [j.jointIndex for j in joints]
        self.joint_lower = np.array([j.lowerLimit for j in joints])
        self.joint_upper = np.array([j.upperLimit for j in joints])
        lower, upper = joint_limits(self.env_id)
        same = np.array_equal(self.joint_lower, lower) and np.array_equal(self.joint_upper, upper)
        if not same:  # pragma: no cover - the action space was declared from the same model file
            raise CpgbenchError(f"{self.env_id}: the simulated joint limits differ from the model's")
        self.max_torque = np.array([r.power * j.power_coef for j in joints])
        self._joint_range = self.joint_upper - self.joint_lower
        # the stock body position is the mean over every part, the floor included; on the hot path it is the
        # robot's link positions (one getLinkStates call) + the base, counted n_base times + the static parts'
        self._part_links: list[int] = []
        self._n_base, self._static_sx, self._static_sy = 0, 0.0, 0.0
        for part in r.parts.values():
            if part.bodies[part.bodyIndex] != self._body:  # the floor: static, read once
                x, y, _ = part.current_position()
                self._static_sx += float(x)
                self._static_sy += float(y)
            elif part.bodyPartIndex >= 0:
                self._part_links.append(part.bodyPartIndex)
            else:
                self._n_base += 1
        self._n_parts = len(r.parts)
        tb = r.robot_body.bodyPartIndex
        if tb >= 0 and tb not in self._part_links:  # pragma: no cover - both robots list the torso as a part
            raise CpgbenchError(f"{self.env_id}: torso link {tb} is not among the parts")
        self._torso_link = self._part_links.index(tb) if tb >= 0 else -1
        self._torso_id = tb  # PyBullet's link index of the torso, -1 = the base
        self._client = st._p._client
        self._foot_of_link = {f.bodyPartIndex: i for i, f in enumerate(r.feet)}
        self._ground = set(st.ground_ids)
        self._zeros = [0.0] * len(self._jidx)
        self._kp = [self.position_gain] * len(self._jidx)
        self._kd = [self.velocity_gain] * len(self._jidx)
        self._force_arr = self.torque_scale * self.max_torque  # torque mode: per unit of action
        self._limit_arr = self.torque_limit * self.max_torque
        self._force = list(self._limit_arr)  # position mode: the force limit
        self.mass = float(sum(self._p.getDynamicsInfo(self._body, i)[0]
                              for i in range(-1, self._p.getNumJoints(self._body))))
        self._cached = True

    # ------------------------------------------------------------------ step
    def step(self, action):
        a = np.asarray(action)
        if a.shape != (len(self._jidx),):
            raise CpgbenchError(f"{self.env_id}: action must have shape ({len(self._jidx)},), got {a.shape}")
        if not math.isfinite(a.sum()):
            raise CpgbenchError(f"{self.env_id}: non-finite action {a.tolist()}")
        if not self.fast:
            return self._stock_step(a)
        p, body, jidx = self._p, self._body, self._jidx
        if self.control == "torque":
            forces = self._force_arr * np.minimum(np.maximum(a, -1.0), 1.0)
            if self.torque_limit < self.torque_scale:  # a fixed limit below the scaled actuator's reach
                forces = np.minimum(np.maximum(forces, -self._limit_arr), self._limit_arr)
            p.setJointMotorControlArray(body, jidx, pybullet.TORQUE_CONTROL, forces=forces.tolist())
        else:
            target = np.minimum(np.maximum(a, self.joint_lower), self.joint_upper)
            p.setJointMotorControlArray(
                body, jidx, pybullet.POSITION_CONTROL, targetPositions=target.tolist(), targetVelocities=self._zeros,
                positionGains=self._kp, velocityGains=self._kd, forces=self._force,
            )
        p.stepSimulation()
        return self._observe(a, forces if self.control == "torque" else None)

    def _observe(self, a: np.ndarray, commanded: np.ndarray | None):
        p, body = self._p, self._body
        pos_t, vel_t, _, tq_t = zip(*p.getJointStates(body, self._jidx))
        pos, vel = np.array(pos_t), np.array(vel_t)
        torque = commanded if commanded is not None else np.array(tq_t)
        j = np.empty(2 * len(pos), dtype=np.float32)
        j[0::2] = 2 * (pos - self.joint_lower) / self._joint_range - 1.0
        j[1::2] = 0.1 * vel
        joint_speeds = j[1::2]
        joints_at_limit = int((np.abs(j[0::2]) > 0.99).sum())

        torso_is_link = self._torso_link >= 0
        ls = p.getLinkStates(body, self._part_links, computeLinkVelocity=1 if torso_is_link else 0)
        base_pos, base_orn = p.getBasePositionAndOrientation(body)
        # mean of the parts' positions (the floor included, as in the stock env): links + base + static parts
        sx, sy = self._static_sx, self._static_sy
        for link in ls:
            q = link[0]
            sx += q[0]
            sy += q[1]
        sx += self._n_base * base_pos[0]
        sy += self._n_base * base_pos[1]
        if torso_is_link:
            tpos, torn, speed = ls[self._torso_link][0], ls[self._torso_link][1], ls[self._torso_link][6]
        else:
            tpos, torn = base_pos, base_orn
            speed = p.getBaseVelocity(body)[0]
        bx, by, bz = sx / self._n_parts, sy / self._n_parts, tpos[2]
        roll, pitch, yaw = p.getEulerFromQuaternion(torn)
        st = self.stock
        dy, dx = st.walk_target_y - by, st.walk_target_x - bx
        angle = math.atan2(dy, dx) - yaw
        dist = math.sqrt(dy * dy + dx * dx)
        c, s = math.cos(-yaw), math.sin(-yaw)
        vx, vy, vz = c * speed[0] - s * speed[1], s * speed[0] + c * speed[1], speed[2]
        more = np.array(
            [bz - self._initial_z, math.sin(angle), math.cos(angle), 0.3 * vx, 0.3 * vy, 0.3 * vz, roll, pitch],
            dtype=np.float32,
        )
        state = np.clip(np.concatenate([more, j, self._feet]), -5, +5)

        alive = float(self._alive_bonus(state[0] + self._initial_z, pitch))
        done = alive < 0 if self.env_id != "HalfCheetahBulletEnv-v0" else False
        finite = bool(np.isfinite(state.sum()))
        done = done or not finite
        potential_old = self._potential
        self._potential = -dist / st.scene.dt
        progress = float(self._potential - potential_old)

        feet = np.zeros(len(self._feet), dtype=np.float32)
        for pt in p.getContactPoints(bodyA=body):
            k = self._foot_of_link.get(pt[3])
            if k is not None and (pt[2], pt[4]) in self._ground:
                feet[k] = 1.0
        self._feet = feet

        if self.control == "position":
            a = torque / (self.torque_scale * self.max_torque)
        n = len(a)
        electricity = st.electricity_cost * float(np.abs(a * joint_speeds).sum() / n)
        electricity += st.stall_torque_cost * float(np.square(a).sum() / n)
        jl = float(st.joints_at_limit_cost * joints_at_limit)
        reward = sum([alive, progress, electricity, jl, 0.0])
        info = {
            "alive": alive, "progress": progress, "electricity": electricity, "joints_at_limit": jl,
            "contacts": feet.copy(), "torque": torque, "joint_vel": vel, "joint_pos": pos,
            "x": float(tpos[0]), "y": float(tpos[1]), "yaw": float(yaw), "vx": float(speed[0]),
        }
        if not finite:
            info["nonfinite"] = True
        return state, reward, bool(done), False, info

    def _alive_bonus(self, z: float, pitch: float) -> float:
        if self.env_id == "AntBulletEnv-v0":
            return +1 if z > 0.26 else -1
        f = self._feet
        return +1 if abs(pitch) < 1.0 and not f[1] and not f[2] and not f[4] and not f[5] else -1

    def _stock_step(self, a: np.ndarray):
        """The stock step, plus the same instrumentation read back from the simulator."""
        st = self.stock
        if self.torque_scale != 1.0 or self.torque_limit != 1.0:
            raise CpgbenchError("torque_scale or torque_limit != 1 needs the fast step (fast=True)")
        state, reward, done, trunc, _ = st.step(a)
        js = self._p.getJointStates(self._body, self._jidx)
        info = dict(zip(REWARD_TERMS, map(float, st.rewards[:4])))
        info.update(
            contacts=np.array(st.robot.feet_contact, dtype=np.float32),
            torque=self.max_torque * np.clip(a, -1.0, 1.0), joint_vel=np.array([s[1] for s in js]),
            joint_pos=np.array([s[0] for s in js]), x=float(st.robot.body_real_xyz[0]),
            y=float(st.robot.body_real_xyz[1]), yaw=float(st.robot.robot_body.pose().rpy()[2]),
            vx=float(st.robot.robot_body.speed()[0]),
        )
        return state, reward, done, trunc, info

    def render(self):
        """With ``render_mode="rgb_array"``: the current frame, (render_height, render_width, 3) ``uint8``, from a
        camera looking at the torso's current position; ``None`` without a render mode."""
        if self.render_mode is None:
            return None
        if not self._cached:
            raise CpgbenchError("render() needs a reset() first: the simulation is built at the first reset")
        c, body = self._client, self._body
        if self._torso_id >= 0:
            target = pybullet.getLinkState(body, self._torso_id, physicsClientId=c)[0]
        else:
            target = pybullet.getBasePositionAndOrientation(body, physicsClientId=c)[0]
        w, h = int(self.render_width), int(self.render_height)
        view = pybullet.computeViewMatrixFromYawPitchRoll(
            cameraTargetPosition=target, distance=self.camera_distance, yaw=self.camera_yaw,
            pitch=self.camera_pitch, roll=0.0, upAxisIndex=2, physicsClientId=c,
        )
        proj = pybullet.computeProjectionMatrixFOV(fov=60.0, aspect=w / h, nearVal=0.1, farVal=100.0,
                                                   physicsClientId=c)
        _, _, rgba, _, _ = pybullet.getCameraImage(
            w, h, viewMatrix=view, projectionMatrix=proj, renderer=pybullet.ER_TINY_RENDERER,
            flags=pybullet.ER_NO_SEGMENTATION_MASK, physicsClientId=c,
        )
        return np.ascontiguousarray(np.asarray(rgba, dtype=np.uint8).reshape(h, w, 4)[:, :, :3])

    def close(self):
        self.stock.close()


def make_env(
    env_id: str,
    control: str = "torque",
    position_gain: float = 0.5,
    velocity_gain: float = 1.0,
    torque_scale: float = 1.0,
    fast: bool = True,
    max_episode_steps: int | None = MAX_EPISODE_STEPS,
    target_angle: float = 0.0,
    render_mode: str | None = None,
    torque_limit: float | None = None,
) -> gymnasium.Env:
    """An instrumented env for ``env_id`` (one of :data:`SUPPORTED_ENVS`), with gymnasium's ``TimeLimit``;
    ``target_angle`` > 0 draws the walk target's direction from U(-target_angle, target_angle) rad at each reset
    (a training randomization; 0 = the stock target straight ahead along +x); ``render_mode="rgb_array"`` makes
    ``render()`` return frames from the torso-following camera."""
    env = LocomotionEnv(env_id, control, position_gain, velocity_gain, torque_scale, fast, target_angle, render_mode,
                        torque_limit)
    if max_episode_steps:
        env = gymnasium.wrappers.TimeLimit(env, max_episode_steps)
    return env

