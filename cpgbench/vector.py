"""A vectorized env that scales on cores: N envs split over W worker processes, one round-trip per batch.

:class:`BatchVectorEnv` follows gymnasium's ``VectorEnv`` interface with ``AutoresetMode.SAME_STEP``
semantics: when an env terminates or truncates, ``step`` returns the *reset* observation for it, and the last
observation of the finished episode in ``infos["final_obs"]`` (valid where ``infos["_final_obs"]``).  Nothing
is dropped: the action given on the next step acts on the new episode.

With ``workers=0`` (or 1) the envs step in this process.  With W >= 2 the envs are split into W contiguous
shares: the calling process steps the first share itself while W - 1 worker processes step the others (on 2
cores, W = 2 keeps both busy; measured, two workers plus a waiting caller synchronize slower than they gain);
actions and results (observations, rewards, flags, final observations and the instrumentation:
reward terms, contacts, torques, x) travel through shared memory, and each worker gets one short pipe message
per batch, not one per env.  ``tests/test_vector.py`` checks it against gymnasium's ``SyncVectorEnv``.

Workers only pay when each stepping process has a core: beside another busy process they wait on each other
and step slower than one process would.  So the env adapts (``adaptive=True``, the default): it times its steps,
and at each ``reset(options={"rebuild": True})`` — where every simulation is new anyway, so the results do not
depend on which process steps which env — it steps every env in this process when the last segment's steps took
longer than stepping them all here would (the caller's own share, timed, scaled to all envs), and goes back to
the workers after a few segments to measure again.  The workers then wait blocked, using no CPU.  It starts
in-process when the machine's load already leaves no core for each stepping process (``os.getloadavg``).
"""

from __future__ import annotations

import multiprocessing as mp
import os
import time
from multiprocessing.connection import Connection

import gymnasium
import numpy as np

from cpgbench.envs import REWARD_TERMS, make_env, robot_spec
from cpgbench.errors import CpgbenchError
from cpgbench.executor import chunks, die_with_parent


class EnvWorkerDied(CpgbenchError):
    """An env worker process died: this env cannot continue (its envs' states are gone with it)."""


_FIELDS = ("obs", "final_obs", "rew", "term", "trunc", "final", "contacts", "torque", "x") + REWARD_TERMS


def _layout(n: int, obs_dim: int, act_dim: int, feet: int) -> dict[str, tuple[tuple[int, ...], str]]:
    lay = {"act": ((n, act_dim), "d"), "obs": ((n, obs_dim), "f"), "final_obs": ((n, obs_dim), "f"),
           "rew": ((n,), "d"), "term": ((n,), "d"), "trunc": ((n,), "d"), "final": ((n,), "d"),
           "contacts": ((n, feet), "f"), "torque": ((n, act_dim), "d"), "x": ((n,), "d")}
    lay.update({k: ((n,), "d") for k in REWARD_TERMS})
    return lay


def _views(raw: dict, lay: dict) -> dict[str, np.ndarray]:
    dt = {"d": np.float64, "f": np.float32}
    return {k: np.frombuffer(raw[k], dtype=dt[t]).reshape(shape) for k, (shape, t) in lay.items()}


class _Batch:
    """Steps a list of envs and writes results into the arrays ``buf`` (rows ``lo:hi``)."""

    def __init__(self, env_id: str, env_kwargs: dict, lo: int, hi: int, buf: dict[str, np.ndarray]):
        self.env_id, self.env_kwargs = env_id, env_kwargs
        self.envs = [make_env(env_id, **env_kwargs) for _ in range(hi - lo)]
        self.lo, self.hi, self.buf = lo, hi, buf

    def reset(self, seeds: list[int | None], rebuild: bool = False) -> None:
        b = self.buf
        if rebuild:  # fresh simulations: a reset of a used PyBullet env is not bit-identical to a new one's
            self.close()
            self.envs = [make_env(self.env_id, **self.env_kwargs) for _ in self.envs]
        for k, env in enumerate(self.envs):
            i = self.lo + k
            obs, info = env.reset(seed=seeds[i])
            b["obs"][i] = obs
            b["final"][i] = 0.0

    def step(self) -> None:
        b = self.buf
        for k, env in enumerate(self.envs):
            i = self.lo + k
            obs, rew, term, trunc, info = env.step(b["act"][i])
            b["rew"][i], b["term"][i], b["trunc"][i] = rew, term, trunc
            for name in REWARD_TERMS:
                b[name][i] = info[name]
            b["contacts"][i], b["torque"][i], b["x"][i] = info["contacts"], info["torque"], info["x"]
            if term or trunc:
                b["final_obs"][i] = obs
                b["final"][i] = 1.0
                obs, _ = env.reset()
            else:
                b["final"][i] = 0.0
            b["obs"][i] = obs

    def close(self) -> None:
        for env in self.envs:
            env.close()


SPIN_S = 0.002  # poll this long before a blocking wait: waking an idle (virtual) CPU costs ~0.1-0.3 ms


def _recv(conn: Connection, spin: bool):
    """``conn.recv()``; with ``spin``, poll for up to SPIN_S first (one step of a batch takes ~1 ms).  Spinning
    only pays when every stepping process has a core of its own."""
    if spin:
        deadline = time.perf_counter() + SPIN_S
        while not conn.poll(0):
            if time.perf_counter() > deadline:
                break
    return conn.recv()


def _worker(conn: Connection, env_id: str, env_kwargs: dict, lo: int, hi: int, raw: dict, lay: dict,
            spin: bool) -> None:
    die_with_parent()  # a killed training leaves no env worker behind
    batch = _Batch(env_id, env_kwargs, lo, hi, _views(raw, lay))
    try:
        while True:
            cmd, arg = _recv(conn, spin)
            if cmd == "step":
                batch.step()
            elif cmd == "reset":
                batch.reset(*arg)
            elif cmd == "close":
                break
            conn.send(None)
    except (EOFError, KeyboardInterrupt):
        pass
    finally:
        batch.close()


def _cores_taken() -> float:
    """The machine's 1-minute load average (the busy processes already there); 0 where it is unknown."""
    try:
        return os.getloadavg()[0]
    except (OSError, AttributeError):
        return 0.0


class _Timing:
    """Step times of the current segment, per mode, to choose the next segment's mode (:class:`BatchVectorEnv`)."""

    RETRY = 4  # segments in-process before the workers are measured again

    def __init__(self):
        self.steps, self.total, self.local = 0, 0.0, 0.0
        self.local_segments = 0

    def add(self, total: float, local: float) -> None:
        self.steps += 1
        self.total += total
        self.local += local

    def choose(self, parallel_now: bool, share: float) -> bool:
        """The next segment's mode (True: workers), from this segment's steps; ``share``: the caller's fraction
        of the envs in parallel mode."""
        if parallel_now:
            # in-process would take the caller's own step time scaled to every env; workers win when faster
            keep = self.steps < 20 or self.total <= self.local / share
            self.local_segments = 0
        else:
            self.local_segments += 1
            keep = False
        nxt = keep if parallel_now else self.local_segments >= self.RETRY
        self.steps, self.total, self.local = 0, 0.0, 0.0
        return nxt


class BatchVectorEnv(gymnasium.vector.VectorEnv):
    """``num_envs`` copies of ``make_env(env_id, **env_kwargs)`` stepped by ``workers`` processes, the caller
    being one of them (0 or 1 = in-process); ``adaptive``: step in-process while that is faster (module doc)."""

    def __init__(self, env_id: str, num_envs: int, workers: int = 0, adaptive: bool = True, **env_kwargs):
        spec = robot_spec(env_id)
        self.num_envs = int(num_envs)
        self.env_id = env_id
        probe = make_env(env_id, **env_kwargs)
        self.single_observation_space = probe.observation_space
        self.single_action_space = probe.action_space
        probe.close()
        self.observation_space = gymnasium.vector.utils.batch_space(self.single_observation_space, self.num_envs)
        self.action_space = gymnasium.vector.utils.batch_space(self.single_action_space, self.num_envs)
        self.metadata = {"autoreset_mode": gymnasium.vector.AutoresetMode.SAME_STEP}
        self.workers = max(0, min(int(workers), self.num_envs))
        lay = _layout(self.num_envs, spec.obs_dim, spec.action_dim, len(spec.foot_names))
        ctx = mp.get_context("spawn")
        raw = {k: ctx.RawArray(t, int(np.prod(shape))) for k, (shape, t) in lay.items()}
        self._buf = _views(raw, lay)
        self._procs, self._conns = [], []
        parts = chunks(list(range(self.num_envs)), max(1, self.workers))
        # the calling process steps the first share itself, while the other W - 1 shares step in worker
        # processes: W = 2 on 2 cores keeps both busy with a single worker to synchronize with per step
        self._local = _Batch(env_id, env_kwargs, parts[0][0], parts[0][-1] + 1, self._buf)
        self._env_id, self._env_kwargs = env_id, env_kwargs
        self._all: _Batch | None = None  # every env in this process, while the workers are slower
        self._share = len(parts[0]) / self.num_envs
        self._adaptive, self._timing = adaptive and self.workers > 1, _Timing()
        self.in_process_segments = 0  # segments stepped in-process while workers exist (for the log)
        if self._adaptive and _cores_taken() + self.workers > (os.cpu_count() or 1) + 0.5:
            self._all = _Batch(env_id, env_kwargs, 0, self.num_envs, self._buf)  # busy machine: start here
        self._spin = 1 < self.workers <= (os.cpu_count() or 1)
        if self.workers > 1:
            for part in parts[1:]:
                parent, child = ctx.Pipe()
                p = ctx.Process(target=_worker, args=(child, env_id, env_kwargs, part[0], part[-1] + 1, raw, lay,
                                                          self._spin),
                                daemon=True)
                p.start()
                self._procs.append(p)
                self._conns.append(parent)

    def _choose_mode(self, rebuild: bool) -> None:
        """At a rebuilding reset: step the next segment in-process or on the workers (module doc)."""
        if self._adaptive and rebuild:
            if self._timing.choose(self._all is None, self._share):
                if self._all is not None:
                    self._all.close()
                    self._all = None
            elif self._all is None:
                self._all = _Batch(self._env_id, self._env_kwargs, 0, self.num_envs, self._buf)
        if self._all is not None:
            self.in_process_segments += 1

    def _call(self, cmd: str, arg=None) -> None:
        if cmd == "reset":
            self._choose_mode(arg[1])
        if self._all is not None:  # every env here; the workers wait, blocked
            self._all.step() if cmd == "step" else self._all.reset(*arg)
            return
        try:
            t0 = time.perf_counter()
            for c in self._conns:
                c.send((cmd, arg))
            self._local.step() if cmd == "step" else self._local.reset(*arg)
            t1 = time.perf_counter()
            for c in self._conns:
                _recv(c, self._spin)
            if cmd == "step" and self._adaptive:
                self._timing.add(time.perf_counter() - t0, t1 - t0)
        except (EOFError, ConnectionResetError, BrokenPipeError):
            dead = [p.pid for p in self._procs if not p.is_alive()]
            raise EnvWorkerDied(f"an env worker process died (pids {dead}); the vector env cannot continue") from None

    def reset(self, *, seed: int | list[int] | None = None, options: dict | None = None):
        """Reset every env (env i gets ``seed + i``).  ``options={"rebuild": True}`` first replaces every
        simulation by a new one, so that the episodes that follow are bit-identical to a fresh process's."""
        if seed is None:
            seeds = [None] * self.num_envs
        elif isinstance(seed, int):
            seeds = [seed + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
        self._call("reset", (seeds, bool((options or {}).get("rebuild", False))))
        return self._buf["obs"].copy(), {}

    def step(self, actions):
        self._buf["act"][:] = np.asarray(actions, dtype=np.float64).reshape(self._buf["act"].shape)
        self._call("step")
        b = self._buf
        final = b["final"].astype(bool)
        infos = {k: b[k].copy() for k in ("contacts", "torque", "x") + REWARD_TERMS}
        infos["final_obs"] = b["final_obs"].copy()
        infos["_final_obs"] = final
        return b["obs"].copy(), b["rew"].copy(), b["term"].astype(bool), b["trunc"].astype(bool), infos

    def close_extras(self, **kwargs) -> None:
        self._local.close()
        if self._all is not None:
            self._all.close()
        for c in self._conns:
            try:
                c.send(("close", None))
            except (BrokenPipeError, OSError):
                pass
        for p in self._procs:
            p.join(timeout=5)
            if p.is_alive():
                p.terminate()
