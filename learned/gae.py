"""Generalized advantage estimation with partial-episode bootstrapping, as a pure function.

For each step t of env e, ``dones[t]`` says the episode ended at that step (terminated or truncated) and
``terminated[t]`` says it ended by a fall.  The value that follows step t is

    V_next = values[t + 1]          if the episode goes on,
             final_values[t]        if it was truncated by the time limit (bootstrap from the final obs),
             0                      if it terminated (a fall: nothing follows).

delta_t = r_t + gamma * V_next - V(s_t); A_t = delta_t + gamma * lambda * A_{t+1} * (1 - done_t).
"""

from __future__ import annotations

import numpy as np


def compute_gae(
    rewards: np.ndarray, values: np.ndarray, last_values: np.ndarray, dones: np.ndarray, terminated: np.ndarray,
    final_values: np.ndarray, gamma: float, lam: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Arrays are (T, N); ``last_values`` (N,) is V of the observation after the rollout.  Returns (adv, ret)."""
    T = rewards.shape[0]
    adv = np.zeros_like(rewards, dtype=np.float64)
    next_adv = np.zeros(rewards.shape[1])
    for t in reversed(range(T)):
        v_next = last_values if t == T - 1 else values[t + 1]
        v_next = np.where(dones[t], np.where(terminated[t], 0.0, final_values[t]), v_next)
        delta = rewards[t] + gamma * v_next - values[t]
        next_adv = delta + gamma * lam * next_adv * (1.0 - dones[t])
        adv[t] = next_adv
    return adv, adv + values
