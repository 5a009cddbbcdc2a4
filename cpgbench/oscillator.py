"""The weakly nonlinear oscillator of thesis Eq. 2.1 (= Eq. 3.3), vectorized over (x, y) pairs.

    xdot = (omega / r) (-y, x) + (alpha / r) (r0^2 - r^2) (x, y)          form="thesis"  (as printed)
    xdot = (omega r0 / r) (-y, x) + (alpha / r) (r0^2 - r^2) (x, y)       form="angular"

As printed (``form="thesis"``) the tangential term has magnitude ``omega``: the state moves along the
circle at *speed* omega, so on the limit cycle r = r0 its angular frequency is ``omega / r0`` (about
omega / 2.4), although the thesis calls omega "the angular frequency of oscillation".  ``form="angular"``
scales the tangential term by r0, so that the angular frequency on the limit cycle is exactly omega.
The radial term is identical in both forms; the limit cycle is the circle of radius r0 in both.
:func:`cycle_frequency` returns the angular frequency a trajectory on the limit cycle actually has.

``alpha=None`` means the thesis's setting ``alpha = omega / 25``.  A state is any array whose last axis has
even length; consecutive entries (0, 1), (2, 3), ... are the (x, y) pairs.  Works on numpy arrays and torch
tensors (gradients flow through), and is safe at r = 0 (the field is 0 there, with finite gradients).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from cpgbench.errors import CpgbenchError, check_omega

FORMS = ("thesis", "angular")
R0 = 2.4
ALPHA_DIVISOR = 25.0
_EPS2 = 1e-12  # added to r^2 so that r (and its gradient) stays finite at the origin


def _check_form(form: str) -> str:
    if form not in FORMS:
        raise CpgbenchError(f"unknown oscillator form {form!r}; choose one of {', '.join(FORMS)}")
    return form


def default_alpha(omega: float) -> float:
    """The thesis's convergence rate, alpha = omega / 25."""
    return omega / ALPHA_DIVISOR


def cycle_frequency(omega: float, r0: float = R0, form: str = "thesis") -> float:
    """Angular frequency (rad/s) of a trajectory on the limit cycle: omega / r0 (thesis) or omega (angular)."""
    _check_form(form)
    check_omega(omega)
    return float(omega) / r0 if form == "thesis" else float(omega)


def euler_cycle(omega: float, dt: float, alpha=None, r0: float = R0, form: str = "thesis") -> tuple[float, float]:
    """Radius and angular frequency of the invariant circle of the *Euler-discretized* field at step ``dt``.

    One explicit Euler step moves a point at radius r tangentially by dt*T (T = omega, or omega*r0 for the
    angular form) and radially by dt*alpha*(r0^2 - r^2), so the discrete map's invariant circle solves
    (r + dt*alpha*(r0^2 - r^2))^2 + (dt*T)^2 = r^2, which lies *outside* r0, and it advances by
    atan2(dt*T, r + dt*alpha*(r0^2 - r^2)) per step.  At the env's dt = 0.0165 s this differs visibly from
    the continuous cycle (e.g. angular form, omega 25: r = 3.7, 16.3 rad/s instead of 25).
    """
    _check_form(form)
    w = check_omega(omega)
    a = w / ALPHA_DIVISOR if alpha is None else float(alpha)
    tang = w if form == "thesis" else w * r0

    def f(r: float) -> float:
        return (r + dt * a * (r0 * r0 - r * r)) ** 2 + (dt * tang) ** 2 - r * r

    lo, hi = r0, r0
    while f(hi) > 0:
        hi *= 1.5
        if hi > 1e6:
            raise CpgbenchError(f"the Euler map at dt={dt} has no invariant circle for omega={omega}")
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if f(mid) > 0 else (lo, mid)
    r = 0.5 * (lo + hi)
    return r, float(np.arctan2(dt * tang, r + dt * a * (r0 * r0 - r * r)) / dt)


def _is_torch(x: Any) -> bool:
    return type(x).__module__.startswith("torch")


def vector_field(state, omega, alpha=None, r0: float = R0, form: str = "thesis"):
    """Eq. 2.1 evaluated pair by pair.  ``omega`` may be a scalar or broadcast against ``state[..., :1]``."""
    _check_form(form)
    if state.shape[-1] % 2:
        raise CpgbenchError(f"oscillator state needs an even last dimension, got shape {tuple(state.shape)}")
    if alpha is None:
        alpha = omega / ALPHA_DIVISOR
    x = state[..., 0::2]
    y = state[..., 1::2]
    r2 = x * x + y * y + _EPS2
    r = r2.sqrt() if _is_torch(state) else np.sqrt(r2)
    tang = omega / r if form == "thesis" else omega * r0 / r
    rad = alpha * (r0 * r0 - r2) / r
    dx = -tang * y + rad * x
    dy = tang * x + rad * y
    if _is_torch(state):
        import torch

        return torch.stack((dx, dy), dim=-1).flatten(-2)
    out = np.empty(np.broadcast_shapes(np.shape(dx), np.shape(x))[:-1] + (state.shape[-1],), dtype=np.result_type(dx))
    out[..., 0::2] = dx
    out[..., 1::2] = dy
    return out


def euler_step(state, omega, dt: float, alpha=None, r0: float = R0, form: str = "thesis"):
    """One explicit Euler step: ``state + dt * vector_field(state)`` (the thesis integrates this way)."""
    return state + dt * vector_field(state, omega, alpha=alpha, r0=r0, form=form)


def integrate(state, omega, dt: float, steps: int, alpha=None, r0: float = R0, form: str = "thesis") -> np.ndarray:
    """Euler-integrate ``steps`` steps; returns the trajectory of shape (steps + 1, *state.shape)."""
    traj = [np.asarray(state, dtype=float)]
    for _ in range(steps):
        traj.append(euler_step(traj[-1], omega, dt, alpha=alpha, r0=r0, form=form))
    return np.stack(traj)
