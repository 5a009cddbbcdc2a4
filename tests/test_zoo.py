"""Every trained artifact shipped in zoo/ still loads and still does what its README says."""

import glob
import json
import os

import numpy as np
import pytest

from cpgbench.evaluator import evaluate, read_csv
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
    shipped = {(r["omega"], r["seed"]): r for r in read_csv(os.path.join(os.path.dirname(path), "eval", "eval.csv"))}
    for r in recs:
        # falls within these steps exactly where its shipped evaluation did (the thesis recipe's policy falls)
        was = shipped[(r["omega"], 0)]
        assert r["fell"] == (was["fell"] and was["episode_steps"] < 300)
        if prov.get("walks", False):  # the README's claim: it walks forward
            assert r["progress_return"] > 0.3 * 300 * prov["min_progress_per_step"]


MODULATING = [p for p in CHECKPOINTS
              if json.load(open(os.path.join(os.path.dirname(p), "provenance.json"))).get("modulates", False)]


@pytest.mark.sim
@pytest.mark.parametrize("path", MODULATING, ids=[os.path.basename(os.path.dirname(p)) for p in MODULATING])
def test_shipped_cvae_still_modulates_its_gait_frequency(path):
    """Observed gait frequency at omega 25 clearly above the one at 10, both near the oscillator's — the median
    over 3 reset seeds, as the README's claim is over its evaluation's 3: one short episode is not robust across
    machines (float results differ from the first update; on one machine ant-cvaec-clock's seed-0 episode at
    omega 10 stepped at half its cycle over 400 steps, near it over 1000)."""
    ctrl = LearnedController(path)
    recs = evaluate(ctrl, [10.0, 25.0], seeds=[0, 1, 2], steps=400)
    med = {w: float(np.median([r["observed_omega"] for r in recs if r["omega"] == w])) for w in (10.0, 25.0)}
    cycle = {r["omega"]: r["cycle_omega"] for r in recs}
    assert med[25.0] > 1.5 * med[10.0]
    for w in (10.0, 25.0):
        assert med[w] == pytest.approx(cycle[w], rel=0.25)


def test_zoo_readme_table_is_the_one_computed_from_the_entries():
    """The zoo table is regenerated from the shipped files (scripts/zoo_table.py --write), never typed by hand."""
    from clirun import run_script

    p = run_script("zoo_table", "--check")
    assert p.returncode == 0, p.stderr[-2000:]


def _at_own_omega(name: str, omega: float) -> list[dict]:
    """A single-omega entry's 400-step episodes at its own omega on reset seeds 0-2, each checked to run forward
    without falling (its README's claim)."""
    recs = evaluate(LearnedController(os.path.join(ZOO, name, "checkpoint.pt")), [omega], seeds=[0, 1, 2], steps=400)
    assert all(not r["fell"] and r["progress_return"] > 0.25 * 400 for r in recs)
    return recs


@pytest.mark.sim
def test_the_halfcheetah_single_omega_25_policy_runs_forward_at_a_fraction_of_its_cycle():
    """zoo/hc-cvae1-25/README.md: at its own omega its feet step at a quarter to a third of the cycle frequency
    (6.0 rad/s for 22.86 over 1000 steps), while it runs forward; the median over 3 reset seeds below half."""
    recs = _at_own_omega("hc-cvae1-25", 25.0)
    assert float(np.median([r["observed_omega"] for r in recs])) < 0.5 * recs[0]["cycle_omega"]


@pytest.mark.sim
def test_the_halfcheetah_single_omega_15_policy_steps_at_its_cycle():
    """zoo/hc-cvae1-15/README.md: at its own omega its feet step at the cycle frequency (14.17 rad/s for 14.16
    over 1000 steps on every reset seed) while it runs forward; each of 3 reset seeds within 5 % over 400 steps."""
    recs = _at_own_omega("hc-cvae1-15", 15.0)
    assert all(r["observed_omega"] == pytest.approx(r["cycle_omega"], rel=0.05) for r in recs)
