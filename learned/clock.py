"""The ``clock`` recipe's internal oscillator: the encoded-state prior runs on its own, at omega.

In the thesis's recipe the field is applied to the *encoding* of the current observation, s_hat_{t+1} =
s_t + dt V(s_t): nothing in the model runs at omega unless the encoder already rotates, and an encoder is free
to take the gait's own phase.  The ``clock`` recipe keeps the same vector field, prior and intrinsic
reward, but propagates the prior's mean as a hidden state of its own — the HMM's latent of Fig. 3.2 — instead of
re-deriving it from each observation:

    c_0 = r0 * s_0 / |s_0| (pair by pair: the first encoding's phase, on the cycle)
    c_{t+1} = c_t + integral of V_omega over one control step (10 Euler sub-steps: the cycle's own frequency)

The policy sees pi(a_t | s_t, c_{t+1}); the intrinsic reward is -beta * ||s_{t+1} - c_{t+1}||^2 / (n_pairs r0^2)
and the KL prior of the ELBO is N(c_t, sigma_o^2 I).  The encoder is thus trained to read the clock's phase
from the robot's state, and the policy is rewarded when the robot's state lets it: when the gait is locked to a
clock that turns at omega's cycle frequency.
"""

from __future__ import annotations

import numpy as np

from cpgbench.oscillator import vector_field

SUBSTEPS = 10


def project_to_cycle(s: np.ndarray, r0: float) -> np.ndarray:
    """Each (x, y) pair scaled to radius r0 (a pair at the origin goes to (r0, 0))."""
    x, y = s[..., 0::2], s[..., 1::2]
    r = np.hypot(x, y)
    safe = np.where(r > 1e-9, r, 1.0)
    out = np.empty_like(s, dtype=float)
    out[..., 0::2] = np.where(r > 1e-9, r0 * x / safe, r0)
    out[..., 1::2] = np.where(r > 1e-9, r0 * y / safe, 0.0)
    return out


def advance(c: np.ndarray, omega: np.ndarray, dt: float, form: str, r0: float, substeps: int = SUBSTEPS) -> np.ndarray:
    """One control step of the clock: ``substeps`` Euler steps of Eq. 2.1; omega is (N,) for c of shape (N, d)."""
    w = np.asarray(omega, dtype=float)[..., None]
    h = dt / substeps
    for _ in range(substeps):
        c = c + h * vector_field(c, w, r0=r0, form=form)
    return c
