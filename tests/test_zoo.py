"""Every trained artifact shipped in zoo/ still loads and still does what its README says."""

import glob
import json
import os

import pytest

from cpgbench.evaluator import evaluate
from learned.policy import LearnedController

ZOO = os.path.join(os.path.dirname(__file__), "..", "zoo")
CHECKPOINTS = sorted(glob.glob(os.path.join(ZOO, "*", "checkpoint.pt")))


@pytest.mark.sim
@pytest.mark.parametrize("path", CHECKPOINTS, ids=[os.path.basename(os.path.dirname(p)) for p in CHECKPOINTS])
def test_shipped_policy_loads_evaluates_and_matches_its_provenance(path):
    ctrl = LearnedController(path)
    prov = json.load(open(os.path.join(os.path.dirname(path), "provenance.json")))
    assert prov["timesteps"] == ctrl.timesteps and prov["seed"] == ctrl.cfg.seed
    recs = evaluate(ctrl, [10.0, 25.0], seeds=[0], steps=300)
    for r in recs:
        assert not r["fell"]
        if prov.get("walks", False):  # the README's claim: it walks forward
            assert r["progress_return"] > 0.3 * 300 * prov["min_progress_per_step"]
