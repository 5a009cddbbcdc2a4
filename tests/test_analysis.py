"""Issue 6's scoring: the verdict logic on hand-made numbers, and the encoded-rotation measurement on the
shipped clock-recipe policy (a short real PyBullet run)."""

import os

import pytest

from learned.analysis import Criteria, encoded_rotation, score

ZOO = os.path.join(os.path.dirname(__file__), "..", "zoo", "ant-cvae-clock", "checkpoint.pt")


def _per_omega(progress, falls=0):
    return {w: {"min_progress": p, "falls": falls} for w, p in zip((10.0, 15.0, 20.0, 25.0), progress)}


def test_score_needs_every_walk_omega_and_no_fall():
    crit = Criteria()
    trk = {"slope_vs_cycle": 0.9, "monotonic": True}
    rot = {10.0: {"rotation_rel_err": 0.1, "steps": 500}, 25.0: {"rotation_rel_err": 0.2, "steps": 500}}
    assert score(_per_omega([800, 600, 700, 900]), trk, rot, crit)["passes"]
    v = score(_per_omega([800, 150, 700, 900]), trk, rot, crit)  # one omega below the bar
    assert not v["walks"] and v["modulates"] and v["rotates"] and not v["passes"]
    assert not score(_per_omega([800, 600, 700, 900], falls=1), trk, rot, crit)["walks"]
    assert not score({10.0: {"min_progress": 900, "falls": 0}}, trk, rot, crit)["walks"]  # omega not evaluated


def test_score_modulation_and_rotation_bars():
    crit = Criteria()
    po = _per_omega([800, 600, 700, 900])
    rot = {10.0: {"rotation_rel_err": 0.1, "steps": 500}}
    assert not score(po, {"slope_vs_cycle": 0.4, "monotonic": True}, rot, crit)["modulates"]
    assert not score(po, {"slope_vs_cycle": 0.9, "monotonic": False}, rot, crit)["modulates"]
    assert not score(po, {"slope_vs_cycle": float("nan"), "monotonic": True}, rot, crit)["modulates"]
    assert not score(po, {"slope_vs_cycle": 0.9, "monotonic": True}, {10.0: {"rotation_rel_err": 0.3, "steps": 500}},
                     crit)["rotates"]
    assert not score(po, {"slope_vs_cycle": 0.9, "monotonic": True}, {10.0: {"rotation_rel_err": 0.1, "steps": 20}},
                     crit)["rotates"]  # an episode that ended at once
    assert not score(po, {"slope_vs_cycle": 0.9, "monotonic": True}, {}, crit)["rotates"]  # MLP: no states


@pytest.mark.sim
def test_encoded_rotation_of_the_clock_policy_follows_omega():
    from learned.policy import LearnedController

    ctrl = LearnedController(ZOO)
    slow, fast = (encoded_rotation(ctrl, w, steps=120) for w in (10.0, 25.0))
    assert slow["steps"] == fast["steps"] == 120
    assert len(slow["angular_velocity"]) == 14  # one per (x, y) pair of Ant's 28-d encoding
    for e in (slow, fast):
        assert e["rotation_rel_err"] < 0.25, e
        assert max(e["mean_rel_radius_error"]) < 0.5
    assert fast["mean_angular_velocity"] > 1.8 * slow["mean_angular_velocity"]
