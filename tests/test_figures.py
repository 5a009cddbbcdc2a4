"""The thesis's figures (scripts/figures.py, cpgbench/figures.py): the stored manifest names exactly the six
figures, PNGs and inputs that exist, and is current with the zoo; the figures that need no simulation redraw from
the stored inputs; an entry added to the zoo is picked up."""

from __future__ import annotations

import json
import os
import shutil

import pytest
from clirun import run_script

from cpgbench import figures, plots

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), ".."))
MANIFEST = os.path.join(ROOT, "zoo", "figures", "figures.json")
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
STALE = "run python scripts/figures.py --out zoo/figures"


def _manifest(path: str = MANIFEST) -> dict:
    with open(path) as f:
        return json.load(f)


def _is_png(path: str) -> bool:
    with open(path, "rb") as f:
        return f.read(8) == PNG_MAGIC and os.path.getsize(path) > 10_000


def test_the_manifest_lists_exactly_the_six_figures_in_order():
    assert list(_manifest()) == list(figures.FIGURE_IDS) == ["Fig. 2.2", "Fig. 2.3", "Fig. 4.2", "Fig. 4.3",
                                                             "Fig. 4.4", "Fig. 4.5"]


@pytest.mark.parametrize("fig", figures.FIGURE_IDS)
def test_each_entry_has_png_files_or_says_why_not(fig):
    e = _manifest()[fig]
    assert e["command"].startswith("python scripts/figures.py"), e["command"]
    assert bool(e["files"]) != bool(e.get("missing")), (fig, "files or a missing reason, not both, not neither")
    for p in e["files"]:
        assert not os.path.isabs(p) and not p.startswith(".."), p  # relative to the repository
        assert _is_png(os.path.join(ROOT, p)), p
    for p in e["inputs"]:
        assert not os.path.isabs(p) and os.path.exists(os.path.join(ROOT, p)), p
    if e["files"]:
        assert len(e["caption"]) > 40, fig


def test_the_captions_of_the_measured_figures_state_their_budget():
    m = _manifest()
    for fig in ("Fig. 4.2", "Fig. 4.4", "Fig. 4.5"):
        if m[fig]["files"]:
            assert "reset seeds x" in m[fig]["caption"] and "control steps" in m[fig]["caption"], fig
    if m["Fig. 4.3"]["files"]:
        assert "control steps" in m["Fig. 4.3"]["caption"]


def test_the_manifest_is_current_with_the_zoo():
    """Every evaluated zoo entry is in Fig. 4.2 (families) or Fig. 4.4 (single-omega runs), every gain study in
    Fig. 4.5: an entry added later makes this fail until the figures are redrawn."""
    m = _manifest()
    for fig, pick in (("Fig. 4.2", lambda e: e["kind"] != "single omega"),
                      ("Fig. 4.4", lambda e: e["kind"] == "single omega")):
        want = {os.path.relpath(os.path.join(e["path"], "eval", "eval.csv"), ROOT)
                for e in figures.zoo_entries() if pick(e)}
        have = {p for p in m[fig]["inputs"] if p.endswith("eval.csv")}
        assert have == want, f"{fig}: {STALE} (stale: {sorted(have ^ want)})"
    studies = {os.path.relpath(p, ROOT) for p in figures.sensitivity_studies()}
    assert studies == {p for p in m["Fig. 4.5"]["inputs"] if p.endswith("sensitivity.csv")}, STALE
    robots = figures.robots([e for e in figures.zoo_entries() if e["kind"] != "single omega"])
    assert [f"zoo/figures/fig4_2_{r}.png" for r in robots] == m["Fig. 4.2"]["files"], STALE


def test_the_manifest_holds_no_machine_path():
    with open(MANIFEST) as f:
        text = f.read()
    for root in ("/" + "work/", "/" + "tmp/", "/" + "root/", "/" + "home/"):
        assert root not in text, root


def test_entries_are_classified_by_what_their_folders_hold():
    kinds = {e["name"]: e["kind"] for e in figures.zoo_entries()}
    assert kinds["cpg-thesis"] == "CPG"
    assert kinds["ant-mlp"] == "plain PPO"
    assert kinds["ant-cvae-clock"] == "family" and kinds["ant-cvaec-clock"] == "family"
    assert kinds["ant-cvae1-10"] == "single omega"
    assert figures.entry_info(os.path.join(ROOT, "zoo", "report")) is None  # no eval/eval.csv


def test_colours_keep_the_reports_and_differ_within_a_figure():
    ref = ["cpg-thesis", "ant-mlp", "ant-cvae-clock"]
    names = ref[:2] + [f"entry-{i}" for i in range(12)]
    c = figures.entry_colors(names, ref)
    assert set(c) == set(names)
    assert all(c[n] == plots.controller_colors(ref)[n] for n in ref[:2])
    assert len(set(c.values())) == len(names)
    assert figures.entry_colors(["a", "b"]) == plots.controller_colors(["a", "b"])


@pytest.mark.slow
def test_figures_without_simulation_redraw_from_the_stored_inputs(tmp_path):
    out = tmp_path / "figs"
    p = run_script("figures", "--out", out, "--only", "2.2", "2.3", "4.2", "4.4", "4.5")
    assert p.returncode == 0, p.stderr
    m = _manifest(str(out / "figures.json"))
    assert list(m) == ["Fig. 2.2", "Fig. 2.3", "Fig. 4.2", "Fig. 4.4", "Fig. 4.5"]
    drawn = {os.path.basename(f) for e in m.values() for f in e["files"]}
    assert drawn == {f for f in os.listdir(out) if f.endswith(".png")}
    assert {"fig2_2_vector_field_thesis.png", "fig2_2_vector_field_angular.png", "fig2_3_field_grid_thesis.png",
            "fig4_2_AntBulletEnv-v0.png", "fig4_2_HalfCheetahBulletEnv-v0.png", "fig4_5_cpg-thesis.png"} <= drawn
    assert all(_is_png(str(out / f)) for f in drawn)
    p = run_script("figures", "--out", out, "--only", "4.3")  # the stored encoded-state figures, added
    assert p.returncode == 0, p.stderr
    m = _manifest(str(out / "figures.json"))
    assert list(m) == list(figures.FIGURE_IDS) and m["Fig. 4.3"]["files"]


def test_an_entry_added_to_the_zoo_is_picked_up_and_a_missing_figure_says_why(tmp_path):
    zoo = tmp_path / "zoo"
    src = os.path.join(ROOT, "zoo")
    for name, new in (("cpg-thesis", "cpg-added"), ("hc-vae-clock", "hc-vae-clock")):
        os.makedirs(zoo / new / "eval")
        for f in ("cpg.json", "config.json", "provenance.json"):
            if os.path.exists(os.path.join(src, name, f)):
                shutil.copy(os.path.join(src, name, f), zoo / new / f)
        shutil.copy(os.path.join(src, name, "eval", "eval.csv"), zoo / new / "eval" / "eval.csv")
    made = figures.build(str(zoo), str(tmp_path / "out"), ["Fig. 4.2", "Fig. 4.3", "Fig. 4.4", "Fig. 4.5"])
    assert [os.path.basename(f) for f in made["Fig. 4.2"]["files"]] == ["fig4_2_AntBulletEnv-v0.png",
                                                                       "fig4_2_HalfCheetahBulletEnv-v0.png"]
    assert any("cpg-added" in p for p in made["Fig. 4.2"]["inputs"])
    for fig in ("Fig. 4.3", "Fig. 4.4", "Fig. 4.5"):
        assert made[fig]["files"] == [] and made[fig]["missing"], fig


def test_bad_input_is_one_line(tmp_path):
    p = run_script("figures", "--out", tmp_path, "--zoo", tmp_path / "nope")
    assert p.returncode == 2 and p.stderr.strip().startswith("error: --zoo")
    p = run_script("figures", "--out", tmp_path, "--encoded-entries", "no-such-entry")
    assert p.returncode == 2 and "no-such-entry" in p.stderr


def test_a_stored_study_names_its_learned_controller_by_the_entry_it_was_swept_from(tmp_path):
    """The HalfCheetah gain study stored its CVAE as `cvae`; its summary.json names zoo/hc-cvae-default."""
    study = tmp_path / "zoo" / "gain-study-halfcheetah"
    os.makedirs(study)
    for f in ("sensitivity.csv", "summary.json"):
        shutil.copy(os.path.join(ROOT, "zoo", "gain-study-halfcheetah", f), study / f)
    assert figures.study_names(str(study)) == {"cvae": "hc-cvae-default"}
    os.makedirs(tmp_path / "out")
    made = figures.sensitivity_entry(str(tmp_path / "zoo"), str(tmp_path / "out"))
    assert made["files"] and os.path.exists(made["files"][0])
    assert "(cpg-halfcheetah-thesis, hc-cvae-default;" in made["caption"] and "cvae;" not in made["caption"]
    os.remove(study / "summary.json")  # without it, the names the CSV stores
    assert figures.study_names(str(study)) == {}
    assert "(cpg-halfcheetah-thesis, cvae;" in figures.sensitivity_entry(str(tmp_path / "zoo"),
                                                                         str(tmp_path / "out"))["caption"]
