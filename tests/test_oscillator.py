import numpy as np
import pytest
import torch

from cpgbench.errors import CpgbenchError
from cpgbench.oscillator import R0, cycle_frequency, euler_cycle, euler_step, integrate, vector_field


def _angular_frequency(traj: np.ndarray, dt: float) -> float:
    ang = np.unwrap(np.arctan2(traj[:, 1], traj[:, 0]))
    return (ang[-1] - ang[0]) / (dt * (len(ang) - 1))


def _rk4(s: np.ndarray, omega: float, dt: float, steps: int, form: str) -> np.ndarray:
    traj = [s]
    for _ in range(steps):
        k1 = vector_field(s, omega, form=form)
        k2 = vector_field(s + dt / 2 * k1, omega, form=form)
        k3 = vector_field(s + dt / 2 * k2, omega, form=form)
        k4 = vector_field(s + dt * k3, omega, form=form)
        s = s + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        traj.append(s)
    return np.stack(traj)


@pytest.mark.parametrize("form", ["thesis", "angular"])
@pytest.mark.parametrize("omega", [10.0, 25.0])
def test_limit_cycle_radius_and_frequency(form, omega):
    """Fine (RK4) integration: the cycle has radius r0 and angular frequency cycle_frequency, from inside and
    from outside it (both starts integrated at once: the field acts pair by pair)."""
    dt = 2e-3
    traj = _rk4(np.array([[0.3, 0.0], [5.0, -1.0]]), omega, dt, 12_000, form)
    for k in range(2):
        r = np.hypot(traj[:, k, 0], traj[:, k, 1])
        assert abs(r[-1] - R0) < 1e-4, (k, r[-1])
        assert _angular_frequency(traj[-2500:, k], dt) == pytest.approx(cycle_frequency(omega, R0, form), rel=1e-4)


@pytest.mark.parametrize("form", ["thesis", "angular"])
def test_euler_at_control_step_has_the_predicted_invariant_circle(form):
    """Euler at the env's dt (0.0165 s) settles on a circle outside r0, turning slower than the cycle."""
    for omega in (10.0, 25.0):
        traj = integrate(np.array([0.5, 0.0]), omega, 0.0165, steps=3000, form=form)
        r = np.hypot(traj[-500:, 0], traj[-500:, 1])
        radius, freq = euler_cycle(omega, 0.0165, form=form)
        assert radius > R0
        assert r.mean() == pytest.approx(radius, rel=1e-3)
        assert _angular_frequency(traj[-500:], 0.0165) == pytest.approx(freq, rel=1e-3)
        if form == "thesis" and omega == 10.0:  # close to the continuous cycle at low speed
            assert freq == pytest.approx(cycle_frequency(omega, R0, form), rel=0.07)


def test_cycle_frequency_forms():
    assert cycle_frequency(24.0, 2.4, "thesis") == pytest.approx(10.0)
    assert cycle_frequency(24.0, 2.4, "angular") == pytest.approx(24.0)
    with pytest.raises(CpgbenchError, match="omega"):
        cycle_frequency(0.0)
    with pytest.raises(CpgbenchError, match="form"):
        cycle_frequency(10.0, form="nope")


def test_pairs_are_independent_and_torch_matches_numpy():
    rng = np.random.default_rng(0)
    s = rng.normal(size=(5, 6))
    for form in ("thesis", "angular"):
        v = vector_field(s, 12.0, form=form)
        for k in range(3):
            assert np.allclose(v[:, 2 * k : 2 * k + 2], vector_field(s[:, 2 * k : 2 * k + 2], 12.0, form=form))
        t = torch.tensor(s, requires_grad=True)
        vt = euler_step(t, 12.0, 0.0165, form=form)
        assert np.allclose(vt.detach().numpy(), euler_step(s, 12.0, 0.0165, form=form))
        vt.sum().backward()
        assert torch.isfinite(t.grad).all()


def test_safe_at_origin():
    z = np.zeros(4)
    assert np.all(np.isfinite(vector_field(z, 10.0)))
    t = torch.zeros(4, requires_grad=True)
    euler_step(t, 10.0, 0.0165).square().sum().backward()
    assert torch.isfinite(t.grad).all()


def test_alpha_default_and_odd_dimension():
    s = np.array([1.0, 0.5])
    assert np.allclose(vector_field(s, 10.0), vector_field(s, 10.0, alpha=10.0 / 25))
    with pytest.raises(CpgbenchError, match="even"):
        vector_field(np.zeros(3), 10.0)
