"""The family check: the verdict logic on hand-made numbers, its tables, and the encoded-rotation measurement on
the shipped clock-recipe policy (a short real PyBullet run)."""

import os

import numpy as np
import pytest

from learned.analysis import Criteria, encoded_rotation, heading_information, map_correlation, phase_map, score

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


def test_phase_map_of_a_synthetic_gait():
    """A gait a = (sin phi, cos phi) read at two clock speeds gives the same map (corr 1); the gait shifted by
    half a cycle gives corr -1; bins never visited are NaN and left out."""
    t = np.arange(400)
    maps = []
    for w, shift in ((10.0, 0.0), (25.0, 0.0), (25.0, np.pi)):
        phi = np.angle(np.exp(1j * w * 0.0165 * t))
        maps.append(phase_map(phi, np.stack([np.sin(phi + shift), np.cos(phi + shift)], 1)))
    assert np.isfinite(maps[0]).all() and maps[0].shape == (16, 2)
    assert map_correlation(maps[0], maps[1]) == pytest.approx(1.0, abs=0.02)
    assert map_correlation(maps[0], maps[2]) == pytest.approx(-1.0, abs=0.02)
    half = phase_map(np.linspace(0, 3.0, 50), np.ones((50, 2)))
    assert np.isnan(half[:8]).all() and np.isfinite(half[8:]).all()


def test_group_summary_counts_runs_and_averages_over_them():
    from learned.checks import group_markdown, markdown

    def row(label, progress, slope, walks):
        po = {w: {"min_progress": p, "falls": 0, "observed_omega": w * slope} for w, p in
              zip((10.0, 15.0, 20.0, 25.0), progress)}
        return {"label": label, "per_omega": po, "tracking": {"slope_vs_cycle": slope}, "walks": walks,
                "modulates": slope >= 0.5, "rotates": True, "passes": walks and slope >= 0.5}

    rows = [row("a0", (600, 600, 600, 600), 1.0, True), row("a1", (0, 200, 400, 600), 0.0, False),
            row("b0", (100, 100, 100, 100), 1.0, False)]
    md = group_markdown(rows, ["a", "a", "b"], (10.0, 15.0, 20.0, 25.0)).splitlines()
    assert md[2] == "| a | a0, a1 | 300 | 400 | 500 | 600 | 0 | 0.50 | 5.0 / 12.5 | 1 / 2 | 1 / 2 | 2 / 2 | 1 / 2 |"
    assert md[3].startswith("| b | b0 | 100 |") and md[3].endswith("| 0 / 1 | 1 / 1 | 1 / 1 | 0 / 1 |")
    # the per-run table: one line per row, a dash for what was not measured, the verdicts last
    for r in rows:
        r.update(recipe="clock", oscillator="angular", timesteps=1_500_000, rotation={},
                 tracking={**r["tracking"], "monotonic": True})
    per_run = markdown(rows, (10.0, 15.0, 20.0, 25.0)).splitlines()
    assert len(per_run) == 2 + len(rows) and per_run[2].startswith("| a0 | clock | angular | 1.50M | 600 | 600 |")
    assert per_run[3].endswith("| **no** | **no** | yes |") and "| — |" in per_run[3]


def test_heading_information_reads_the_heading_exactly_from_the_observation():
    """The heading is an observation entry, so its read-out from the (affinely normalized) observation is exact;
    from the clock policy's latent deviation it is whatever the encoder kept (between 0 and 1)."""
    from learned.policy import LearnedController

    ctrl = LearnedController(ZOO)
    h = heading_information(ctrl, 15.0, steps=100, seeds=(0,))
    assert h["samples"] == 99 and h["heading_var"] > 0
    assert h["r2_from_obs"] == pytest.approx(1.0, abs=1e-6)
    assert -1e-9 <= h["r2_from_latent"] <= 1.0
    short = heading_information(ctrl, 15.0, steps=40, seeds=(0,))  # 39 samples for 29 coefficients: no read-out
    assert np.isnan(short["r2_from_latent"]) and np.isnan(short["r2_from_obs"])


@pytest.mark.sim
def test_conditioning_swap_feeds_the_encoder_another_omega_and_keeps_the_clock():
    from cpgbench.errors import CpgbenchError
    from cpgbench.evaluator import evaluate
    from learned.analysis import conditioning_swap
    from learned.policy import LearnedController

    obs = np.linspace(-1.0, 1.0, 28)
    cvae = LearnedController(ZOO)
    acts, steps = {}, {}
    for enc in (None, 10.0):
        cvae.condition_encoder_on(enc)
        cvae.reset(15.0, 0)
        acts[enc] = cvae.act(obs)
        c1 = cvae.clock.copy()
        cvae.act(obs)
        steps[enc] = np.angle((cvae.clock[0, 0::2] + 1j * cvae.clock[0, 1::2]) / (c1[0, 0::2] + 1j * c1[0, 1::2]))
    assert not np.allclose(acts[None], acts[10.0])  # the encoder's input changed ...
    np.testing.assert_allclose(steps[10.0], steps[None], rtol=1e-6)  # ... the clock's speed did not
    np.testing.assert_allclose(steps[None], 15.0 * 0.0165, rtol=0.05)  # one control step at omega 15
    cvae.condition_encoder_on(None)

    vae = LearnedController(os.path.join(os.path.dirname(ZOO), "..", "ant-vae-clock", "checkpoint.pt"))
    same = []
    for enc in (None, 25.0):  # the VAE's encoder does not see omega: nothing changes
        vae.condition_encoder_on(enc)
        vae.reset(15.0, 0)
        same.append(vae.act(obs))
    np.testing.assert_array_equal(same[0], same[1])

    rows = conditioning_swap(cvae, [15.0], seeds=(0,), steps=30)
    assert [r["encoder_omega"] for r in rows] == [15.0, 10.0, 25.0] and cvae.encoder_omega is None
    plain = evaluate(cvae, [15.0], seeds=(0,), steps=30)[0]
    assert rows[0]["mean_progress"] == pytest.approx(plain["progress_return"])

    mlp = LearnedController(os.path.join(os.path.dirname(ZOO), "..", "ant-mlp", "checkpoint.pt"))
    with pytest.raises(CpgbenchError, match="clock-recipe representation model"):
        mlp.condition_encoder_on(10.0)


def test_peak_and_final_of_a_training_curve(tmp_path):
    from cpgbench.errors import CpgbenchError
    from learned.curves import peak_and_final, read_curve

    rows = [("update", "timesteps", "ep_progress", "intrinsic_weight")]
    prog = ["nan", 10, 50, 200, 600, 500, 100, 80]
    for i, p in enumerate(prog):
        rows.append((i + 1, 1000 * (i + 1), p, min(1.0, 0.2 * i)))
    (tmp_path / "progress.csv").write_text("\n".join(",".join(map(str, r)) for r in rows) + "\n")
    curve = read_curve(str(tmp_path), "ep_progress")
    assert [t for t, _, _ in curve] == [2000, 3000, 4000, 5000, 6000, 7000, 8000]  # the nan row skipped
    r = peak_and_final(curve)
    assert (r["peak"], r["peak_at"], r["weight_at_peak"], r["final"], r["final_at"]) == (600, 5000, 0.8, 80, 8000)
    assert r["final_over_peak"] == pytest.approx(80 / 600)
    r2 = peak_and_final(curve, window=2)  # means of consecutive pairs: (600 + 500) / 2 is the peak, ending at 6000
    assert (r2["peak"], r2["peak_at"], r2["final"]) == (550, 6000, 90)
    with pytest.raises(CpgbenchError, match="no column"):
        read_curve(str(tmp_path), "nope")
    (tmp_path / "other.csv").write_text("step,ep_progress\n1,2\n")
    with pytest.raises(CpgbenchError, match="no column 'timesteps'"):
        read_curve(str(tmp_path / "other.csv"), "ep_progress")
    with pytest.raises(CpgbenchError, match="window"):
        peak_and_final(curve, window=99)
    # an empty cell (a column added after the run began, e.g. lr on a resumed log) is skipped like a NaN
    (tmp_path / "resumed.csv").write_text("timesteps,lr\n1000,\n2000,5e-05\n")
    assert read_curve(str(tmp_path / "resumed.csv"), "lr") == [(2000, 5e-05, pytest.approx(float("nan"), nan_ok=True))]
    (tmp_path / "bad.csv").write_text("timesteps,lr\n1000,abc\n")
    with pytest.raises(CpgbenchError, match="non-numeric 'lr'"):
        read_curve(str(tmp_path / "bad.csv"), "lr")


def test_check_run_evaluates_the_reset_seeds_from_first_seed(monkeypatch):
    """A held-out check (``--first-seed``) must evaluate reset seeds past the ones a checkpoint was chosen on."""
    import learned.analysis as analysis

    seen = {}

    class Stop(Exception):
        pass

    def fake_evaluate(ctrl, grid, seeds, steps, **kw):
        seen["grid"], seen["seeds"] = grid, list(seeds)
        raise Stop

    monkeypatch.setattr(analysis, "evaluate", fake_evaluate)
    with pytest.raises(Stop):
        analysis.check_run(None, [12.5], 2, first_seed=2)
    assert seen["seeds"] == [2, 3]
    assert seen["grid"] == [10.0, 12.5, 15.0, 20.0, 25.0]  # the walk omegas are always in the grid
    with pytest.raises(Stop):
        analysis.check_run(None, [12.5], 3)
    assert seen["seeds"] == [0, 1, 2]
    with pytest.raises(ValueError, match="first_seed"):
        analysis.check_run(None, [12.5], 2, first_seed=-1)


def test_a_continuous_p_omega_is_judged_at_the_omegas_of_its_range():
    """The rotation and tracking bars are judged at the trained omegas: a discrete p(omega)'s values, every
    checked omega inside a continuous p(omega)'s range (none would leave the rotation bar unjudgeable)."""
    import os

    from learned.analysis import trained_at
    from learned.policy import LearnedController

    zoo = os.path.join(os.path.dirname(__file__), "..", "zoo")
    grid = [10.0, 12.5, 15.0, 20.0, 25.0, 30.0]
    cont = LearnedController(os.path.join(zoo, "ant-cvaec-clock", "checkpoint.pt"))
    assert cont.trained_omegas == () and trained_at(cont, grid) == [10.0, 12.5, 15.0, 20.0, 25.0]
    disc = LearnedController(os.path.join(zoo, "ant-cvae4-clock", "checkpoint.pt"))
    assert trained_at(disc, grid) == [10.0, 15.0, 20.0, 25.0]
    assert trained_at(LearnedController(os.path.join(zoo, "ant-mlp", "checkpoint.pt")), grid) == []
