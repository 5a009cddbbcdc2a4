"""The results-at-a-glance table's choice of the best entry per robot and family (cpgbench.zoo)."""

import json
import os

from cpgbench.evaluator import COLUMNS, write_csv
from cpgbench.zoo import best_entries, glance

OMEGAS = (10.0, 15.0, 20.0, 25.0)


def _entry(zoo, name, progress, stride):
    """A learned-family entry whose episodes make ``progress`` per 1000 steps and step at ``stride(omega)``."""
    d = os.path.join(zoo, name)
    os.makedirs(os.path.join(d, "eval"))
    with open(os.path.join(d, "config.json"), "w") as f:
        json.dump({"variant": "cvae", "omegas": list(OMEGAS), "timesteps": 2_000_000}, f)
    recs = []
    for w in OMEGAS:
        for s in range(3):
            r = dict.fromkeys(COLUMNS, 0.0)
            r.update(controller=name, env="HalfCheetahBulletEnv-v0", omega=w, seed=s, steps=1000,
                     progress_return=progress + 10 * s, cycle_omega=0.92 * w, observed_omega=stride(w), fell=False,
                     episode_steps=1000)
            recs.append(r)
    write_csv(recs, os.path.join(d, "eval", "eval.csv"))


def test_a_family_whose_gait_follows_omega_beats_a_faster_one_gait_entry(tmp_path):
    zoo = str(tmp_path)
    _entry(zoo, "one-gait", 1600.0, lambda w: 8.0 + 0.01 * w)  # faster, same stride at every omega
    _entry(zoo, "follows", 1200.0, lambda w: 0.92 * w)
    assert not glance(os.path.join(zoo, "one-gait")).modulates and glance(os.path.join(zoo, "follows")).modulates
    assert best_entries(zoo)[("HalfCheetahBulletEnv-v0", "learned family")].name == "follows"


def test_without_a_following_entry_the_fastest_is_best(tmp_path):
    zoo = str(tmp_path)
    _entry(zoo, "slow", 900.0, lambda w: 8.0)
    _entry(zoo, "fast", 1600.0, lambda w: 9.0 - 0.01 * w)
    _entry(zoo, "not-monotonic", 1000.0, lambda w: {10.0: 9.0, 15.0: 14.0, 20.0: 13.0, 25.0: 23.0}[w])
    assert not glance(os.path.join(zoo, "not-monotonic")).modulates
    assert best_entries(zoo)[("HalfCheetahBulletEnv-v0", "learned family")].name == "fast"


def test_the_slope_column_is_the_slope_the_bar_judges(tmp_path):
    """One slope: observed against cycle gait frequency; a stride at 0.51 of the cycle passes the 0.5 bar,
    one just below does not."""
    zoo = str(tmp_path)
    _entry(zoo, "tracks", 1200.0, lambda w: 0.92 * w)
    _entry(zoo, "half", 1200.0, lambda w: 0.51 * 0.92 * w + 1.0)
    _entry(zoo, "below", 1200.0, lambda w: 0.49 * 0.92 * w + 1.0)
    assert abs(glance(os.path.join(zoo, "tracks")).slope - 1.0) < 1e-9
    half, below = glance(os.path.join(zoo, "half")), glance(os.path.join(zoo, "below"))
    assert abs(half.slope - 0.51) < 1e-9 and half.modulates
    assert abs(below.slope - 0.49) < 1e-9 and not below.modulates


def test_what_an_entry_is_names_the_clock_recipes_beta_only():
    """The clock recipe's beta weighs its normalized term and is part of what a learned entry is; the thesis's
    weighs the raw term (Table 4.2's 10 or 2.5), not comparable, so it is left out."""
    from cpgbench.zoo import _what

    clock = {"variant": "cvae", "recipe": "clock", "beta": 3.0, "omegas": [10.0, 25.0], "timesteps": 1_720_320}
    assert _what("learned family", clock) == "CVAE, p(omega) {10, 25}, beta 3, 1.7M steps"
    thesis = {**clock, "recipe": "thesis", "beta": 10.0, "timesteps": 3_000_000}
    assert _what("learned family", thesis) == "CVAE, p(omega) {10, 25}, 3M steps"
