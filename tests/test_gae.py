import numpy as np
import pytest

from learned.gae import compute_gae


def test_gae_matches_hand_computation_with_truncation_and_termination():
    g, lam = 0.9, 0.8
    # one env, 4 steps: step 1 is truncated (bootstrap from its final obs value 5), step 3 terminates
    r = np.array([[1.0], [2.0], [3.0], [4.0]])
    v = np.array([[0.5], [1.0], [1.5], [2.0]])
    dones = np.array([[0.0], [1.0], [0.0], [1.0]])
    term = np.array([[0.0], [0.0], [0.0], [1.0]])
    final_v = np.array([[0.0], [5.0], [0.0], [9.0]])  # 9 must be ignored: a fall does not bootstrap
    last_v = np.array([7.0])  # must be ignored too: the last step terminated
    adv, ret = compute_gae(r, v, last_v, dones, term, final_v, g, lam)
    d3 = 4.0 - 2.0
    d2 = 3.0 + g * 2.0 - 1.5
    d1 = 2.0 + g * 5.0 - 1.0
    d0 = 1.0 + g * 1.0 - 0.5
    a3, a2 = d3, d2 + g * lam * d3
    a1 = d1
    a0 = d0 + g * lam * a1
    np.testing.assert_allclose(adv[:, 0], [a0, a1, a2, a3])
    np.testing.assert_allclose(ret, adv + v)


def test_gae_bootstraps_from_last_value_when_the_episode_goes_on():
    r, v = np.zeros((1, 2)), np.zeros((1, 2))
    z = np.zeros((1, 2))
    adv, _ = compute_gae(r, v, np.array([1.0, 2.0]), z, z, z, 0.5, 0.9)
    assert adv[0].tolist() == pytest.approx([0.5, 1.0])
