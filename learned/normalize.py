"""Running observation and reward normalization (as Stable-Baselines3's VecNormalize), saved with checkpoints."""

from __future__ import annotations

import numpy as np


class RunningMeanStd:
    def __init__(self, shape: tuple[int, ...] = ()):
        self.mean = np.zeros(shape)
        self.var = np.ones(shape)
        self.count = 1e-4

    def update(self, x: np.ndarray) -> None:
        b_mean, b_var, b_count = x.mean(axis=0), x.var(axis=0), x.shape[0]
        delta = b_mean - self.mean
        tot = self.count + b_count
        self.mean = self.mean + delta * b_count / tot
        m2 = self.var * self.count + b_var * b_count + delta**2 * self.count * b_count / tot
        self.var = m2 / tot
        self.count = tot

    def state(self) -> dict:
        return {"mean": self.mean.tolist(), "var": self.var.tolist(), "count": self.count}

    def load(self, d: dict) -> None:
        self.mean, self.var, self.count = np.array(d["mean"]), np.array(d["var"]), float(d["count"])


class Normalizer:
    """Observation (clip 10) and reward (by the std of the discounted return, clip 10) normalization."""

    def __init__(self, obs_dim: int, num_envs: int, gamma: float, clip: float = 10.0, eps: float = 1e-8):
        self.obs_rms = RunningMeanStd((obs_dim,))
        self.ret_rms = RunningMeanStd(())
        self.returns = np.zeros(num_envs)
        self.gamma, self.clip, self.eps = gamma, clip, eps

    def obs(self, o: np.ndarray, update: bool = False) -> np.ndarray:
        if update:
            self.obs_rms.update(o)
        return np.clip((o - self.obs_rms.mean) / np.sqrt(self.obs_rms.var + self.eps), -self.clip, self.clip)

    def reward(self, r: np.ndarray, dones: np.ndarray) -> np.ndarray:
        self.returns = self.returns * self.gamma + r
        self.ret_rms.update(self.returns)
        out = np.clip(r / np.sqrt(self.ret_rms.var + self.eps), -self.clip, self.clip)
        self.returns[dones] = 0.0
        return out

    def state(self) -> dict:
        return {"obs_rms": self.obs_rms.state(), "ret_rms": self.ret_rms.state(), "returns": self.returns.tolist()}

    def load(self, d: dict) -> None:
        self.obs_rms.load(d["obs_rms"])
        self.ret_rms.load(d["ret_rms"])
        self.returns = np.array(d["returns"])
