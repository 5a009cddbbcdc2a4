import numpy as np
import pytest

from cpgbench import metrics
from cpgbench.errors import CpgbenchError

DT = 0.0165


def square_train(omega: float, steps: int, duty: float = 0.5, phase: float = 0.0) -> np.ndarray:
    t = np.arange(steps) * DT
    return (((omega * t + phase) / (2 * np.pi)) % 1.0 < duty).astype(int)


@pytest.mark.parametrize("omega", [6.0, 10.0, 15.0, 25.0])
def test_clean_train_frequency(omega):
    c = np.column_stack([square_train(omega, 1000, phase=p) for p in (0.0, 1.0, 2.0, 3.0)])
    assert metrics.gait_frequency(c, DT) == pytest.approx(omega, rel=0.02)
    assert metrics.duty_factor(c) == pytest.approx(0.5, abs=0.03)


def test_chatter_does_not_double_count():
    rng = np.random.default_rng(0)
    omega = 10.0
    c = square_train(omega, 1000, duty=0.6)
    noisy = c.copy()
    edges = np.flatnonzero(np.diff(c)) + 1
    for e in edges:  # flicker for up to 2 steps on each side of every edge
        for k in range(-2, 3):
            if 0 <= e + k < len(c) and rng.random() < 0.5:
                noisy[e + k] = 1 - noisy[e + k]
    naive = 2 * np.pi * (np.diff(noisy) == 1).sum() / (len(c) * DT)
    assert naive > 1.4 * omega  # naive counting is badly inflated
    assert metrics.gait_frequency(noisy[:, None], DT) == pytest.approx(omega, rel=0.05)


def test_no_steps_and_partial_cycles():
    assert metrics.gait_frequency(np.ones((500, 2)), DT) == 0.0
    one = np.zeros((500, 1))
    one[200:] = 1
    assert metrics.gait_frequency(one, DT) == 0.0
    # the first/last partial cycles do not bias the rate
    c = square_train(10.0, 333, phase=2.0)[:, None]
    assert metrics.gait_frequency(c, DT) == pytest.approx(10.0, rel=0.03)


def test_relative_swing_filter_removes_bounces():
    c = square_train(10.0, 1000, duty=0.5)
    bounced = c.copy()
    stance_mid = [s + 8 for s in np.flatnonzero(np.diff(c) == 1) + 1 if s + 12 < len(c)]
    for s in stance_mid:
        bounced[s : s + 4] = 0  # a 4-step lift in the middle of each stance
    assert metrics.gait_frequency(bounced[:, None], DT) > 15
    assert metrics.gait_frequency(bounced[:, None], DT, rel_swing=0.6) == pytest.approx(10.0, rel=0.05)


def test_bad_contacts():
    with pytest.raises(CpgbenchError, match="shape"):
        metrics.gait_frequency(np.zeros(10), DT)
    with pytest.raises(CpgbenchError, match="0 and 1"):
        metrics.gait_frequency(np.full((10, 2), 0.5), DT)
    with pytest.raises(CpgbenchError, match="dt"):
        metrics.gait_frequency(np.zeros((10, 2)), 0.0)


def test_effort_summary():
    tau = np.array([[1.0, -2.0], [3.0, 0.0]])
    qd = np.array([[2.0, 1.0], [-1.0, 5.0]])
    e = metrics.effort_summary(tau, qd, dt=0.5, distance=2.0, mass=1.0)
    assert e["mean_abs_torque"] == pytest.approx(1.5)
    assert e["mean_sq_torque"] == pytest.approx(3.5)
    assert e["mean_power"] == pytest.approx((4.0 + 3.0) / 2)
    assert e["cost_of_transport"] == pytest.approx(7.0 * 0.5 / (9.81 * 2.0))


def test_stride_frequency_counts_double_taps_once():
    c = square_train(10.0, 1000, duty=0.5)
    tapped = c.copy()
    for s in np.flatnonzero(np.diff(c) == 1) + 1:
        if s + 12 < len(c):
            tapped[s + 6 : s + 10] = 0  # the foot lifts for 4 steps mid-stance: a second touchdown per cycle
    both = np.column_stack([tapped, square_train(10.0, 1000, phase=2.0), square_train(10.0, 1000, phase=4.0)])
    assert metrics.gait_frequency(tapped[:, None], DT) > 18  # literal touchdown counting doubles it
    assert metrics.stride_frequency(both, DT) == pytest.approx(10.0, rel=0.02)
    dragging = np.column_stack([both, np.ones(1000)])  # a limb that never lifts does not step
    assert metrics.stride_frequency(dragging, DT) == pytest.approx(10.0, rel=0.02)
    assert metrics.stride_frequency(np.ones((300, 2)), DT) == 0.0


def test_path_summary_on_a_circle_and_a_line():
    from cpgbench.metrics import path_summary

    # one and a half turns of a circle of radius 2, heading tangent to it: net turn 3 pi, path 6 pi,
    # the yaw wrapping through +-pi twice on the way
    th = np.linspace(0, 3 * np.pi, 3001)
    yaw = np.angle(np.exp(1j * (th + np.pi / 2)))
    s = path_summary(2 * np.cos(th), 2 * np.sin(th), yaw)
    assert s["net_turn"] == pytest.approx(3 * np.pi, rel=1e-6)
    assert s["path_length"] == pytest.approx(6 * np.pi, rel=1e-5)
    assert s["distance_y"] == pytest.approx(0.0, abs=1e-9)
    line = path_summary(np.arange(5.0), 0.5 * np.arange(5.0), np.full(5, 0.3))
    assert line == pytest.approx({"distance_y": 2.0, "path_length": 4 * np.hypot(1, 0.5), "net_turn": 0.0})


def test_spectral_share_and_peak_of_two_sinusoids():
    # amplitude 2 at 9.3 rad/s on both joints (power 4 + 4) and 1 at 22.86 on one (power 1), plus offsets:
    # the share at 22.86 is 1 / 9, at 9.3 it is 8 / 9, and the peak is at 9.3
    t = np.arange(900) * DT
    x = np.column_stack([2 * np.sin(9.3 * t + 0.3) + np.sin(22.86 * t) + 3.0, 2 * np.cos(9.3 * t) - 0.5])
    assert metrics.spectral_share(x, DT, 22.86) == pytest.approx(1 / 9, abs=0.005)
    assert metrics.spectral_share(x, DT, 9.3) == pytest.approx(8 / 9, abs=0.005)
    assert metrics.spectral_share(x, DT, 15.0) < 0.002
    assert metrics.spectral_peak(x, DT) == pytest.approx(9.3, abs=2 * np.pi / (900 * DT))
    assert metrics.spectral_share(np.ones((100, 3)), DT, 10.0) == 0.0  # no motion, no share


def test_phase_explained_share_of_a_locked_and_an_unlocked_signal():
    # the clock turns at 22.86 rad/s; one joint follows it (two harmonics), one moves at 9.3 rad/s
    t = np.arange(900) * DT
    phase = 22.86 * t + 0.4
    locked = np.column_stack([np.sin(phase) + 0.5 * np.cos(2 * phase) + 1.0, np.cos(phase - 1.0)])
    other = 2 * np.sin(9.3 * t)
    assert metrics.phase_explained(phase, locked) == pytest.approx(1.0, abs=1e-9)
    assert abs(metrics.phase_explained(phase, other)) < 0.05
    # both together: the locked part's share of the variance (0.5 + 0.125 + 0.5 of that and 2 more)
    both = np.column_stack([locked, other])
    assert metrics.phase_explained(phase, both) == pytest.approx(1.125 / 3.125, abs=0.02)
    assert np.isnan(metrics.phase_explained(phase, np.ones(900)))  # no motion, nothing to explain
    with pytest.raises(CpgbenchError, match="phase fit"):
        metrics.phase_explained(phase[:-1], locked)
    with pytest.raises(CpgbenchError, match="phase fit"):
        metrics.phase_explained(phase[:20], locked[:20])


@pytest.mark.parametrize("bad", [np.zeros(5), np.full((50, 2), np.nan), np.zeros((4, 4, 4))])
def test_spectrum_rejects_short_or_nonfinite_signals(bad):
    with pytest.raises(CpgbenchError, match="spectrum"):
        metrics.spectral_share(bad, DT, 10.0)
