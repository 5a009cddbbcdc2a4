"""The side-by-side report as a reader meets it: markdown tables that render, numbers for people, one colour per
controller in every figure, and a rebuild from the stored files that reproduces the stored report."""

from __future__ import annotations

import csv
import json
import math
import os
import re
import shutil

import numpy as np
import pytest
from clirun import run_script

from cpgbench import plots, report
from cpgbench.errors import CpgbenchError
from cpgbench.evaluator import COLUMNS, write_csv
from cpgbench.report import build_report, fmt_ci, fmt_num, fmt_pct, rebuild_report

ROOT = os.path.join(os.path.dirname(__file__), "..")
ZOO_REPORT = os.path.join(ROOT, "zoo", "report")
ZOO_REPORTS = [os.path.join(ROOT, "zoo", d) for d in ("report", "report-halfcheetah")]  # one per robot
DELIMITER = re.compile(r"\|(\s*:?-+:?\s*\|)+")


def _cells(line: str) -> list[str]:
    return [c.strip() for c in re.split(r"(?<!\\)\|", line.strip().strip("|"))]


def tables(text: str) -> list[list[list[str]]]:
    """Every GFM table of ``text`` (outside code blocks) as rows of cells, header first; asserts that each has a
    valid delimiter row under its header and that every row has the header's cell count."""
    lines, out, in_code = text.splitlines(), [], False
    for i, line in enumerate(lines):
        in_code ^= line.startswith("```")
        if in_code or not line.startswith("|") or (i > 0 and lines[i - 1].startswith("|")):
            continue
        assert i + 1 < len(lines) and DELIMITER.fullmatch(lines[i + 1].strip()), f"line {i + 1}: no delimiter row"
        n = len(_cells(line))
        assert len(_cells(lines[i + 1])) == n, f"line {i + 2}: delimiter row of {len(_cells(lines[i + 1]))} cells, " \
                                                f"header of {n}"
        rows = [_cells(line)]
        for j in range(i + 2, len(lines)):
            if not lines[j].strip():
                break
            assert lines[j].startswith("|"), f"line {j + 1}: a paragraph glued to a table becomes one of its rows"
            assert len(_cells(lines[j])) == n, f"line {j + 1}: {len(_cells(lines[j]))} cells, header {n}"
            rows.append(_cells(lines[j]))
        out.append(rows)
    return out


def test_the_table_parser_catches_a_raw_pipe_in_a_header():
    bad = "| omega | mean |tau| |\n|---|---|\n| 10.0 | 123 |\n"
    with pytest.raises(AssertionError):
        tables(bad)
    assert tables("| a | b \\| c |\n|---|---|\n| 1 | 2 |\n") == [[["a", "b \\| c"], ["1", "2"]]]


# ---------------------------------------------------------------- synthetic records

def _record(name, w, seed, cycle, progress, cot=1.0, fell=False, trace=False):
    rec = {k: 0.0 for k in COLUMNS}
    rec.update(controller=name, env="AntBulletEnv-v0", omega=float(w), seed=seed, steps=200, episode_steps=200,
               progress_return=progress, total_return=progress + 150.0, mean_abs_torque=120.0 + seed,
               mean_sq_torque=20000.0 + 50 * seed, mean_power=1500.0 + 10 * seed, cycle_omega=cycle,
               observed_omega=(cycle if math.isfinite(cycle) else 12.8) * (1 + 0.001 * seed),
               distance_x=progress / 60.0, fell=fell, cost_of_transport=cot, position_gain=float("nan"))
    if trace:
        t = np.arange(200)
        contacts = np.stack([(np.sin(0.3 * t + k * np.pi / 2) > 0).astype(float) for k in range(4)], 1)
        rec["trace"] = {"contacts": contacts, "limb_names": ("front_left_foot", "front_right_foot", "left_back_foot",
                                                            "right_back_foot"), "dt": 0.0165, "x": t, "torque": t}
    return rec


def synthetic_entries(traces: bool = True) -> dict[str, dict]:
    ws, seeds = (10.0, 17.5, 25.0), (0, 1, 2)
    cpg = [_record("cpg-thesis", w, s, w / 2.4, 1000.0 * w / 10 + 13 * s, trace=traces) for w in ws for s in seeds]
    cvae = [dict(_record("ant-cvae", w, s, 0.96 * w, 1400.0 + 100 * s, fell=(w == 25.0 and s == 2)),
                 flag="" if w in (10.0, 25.0) else "untrained omega") for w in ws for s in seeds]
    mlp = [_record("ant-mlp", w, s, float("nan"), 2200.0 + 30 * s, cot=float("nan") if w == 10.0 else 1.1)
           for w in ws for s in seeds]
    return {
        "cpg-thesis": {"describe": {"name": "cpg-thesis", "file": "zoo/x/cpg.json", "config": {"form": "thesis",
                                                                                              "r0": 2.4}},
                       "records": cpg, "trained": (10.0, 25.0), "control": "position"},
        "ant-cvae": {"describe": {"name": "ant-cvae", "file": "zoo/y/checkpoint.pt",
                                  "config": {"variant": "cvae", "oscillator": "angular", "r0": 2.4,
                                             "omegas": [10.0, 25.0], "omega_range": None}},
                     "records": cvae, "trained": (10.0, 25.0), "control": "torque"},
        "ant-mlp": {"describe": {"name": "ant-mlp", "file": "zoo/z/checkpoint.pt",
                                 "config": {"variant": "mlp", "omegas": [10.0, 25.0], "omega_range": None}},
                    "records": mlp, "trained": (), "control": "torque"},
    }


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    (out / "gait_0_omega10.png").write_bytes(b"old")  # an index-named diagram of an older report: replaced
    (out / "gait_7_omega10.png").write_bytes(b"old")  # no controller 7 now: not replaced, so kept
    entries = synthetic_entries()
    data = build_report(entries, str(out))
    return out, entries, data


def test_every_table_of_a_generated_report_renders(synthetic):
    out, _, _ = synthetic
    text = (out / "report.md").read_text()
    found = tables(text)
    assert len(found) >= 6  # summary, 3 controllers, 3 claims, the gait diagrams
    body = "\n".join(" ".join(c for row in t for c in row) for t in found)
    for bad in ("nan", "e+0", "continuous/none", "|tau|"):
        assert bad not in body, bad
    assert "U(" not in text and "none" in found[0][3]  # the MLP: no training omegas, said plainly


def test_the_tables_show_cycle_frequency_units_intervals_and_dashes(synthetic):
    out, _, _ = synthetic
    text = (out / "report.md").read_text()
    cpg = next(t for t in tables(text) if t[0][0] == "commanded omega (rad/s)")
    assert cpg[0][1] == "cycle freq. (rad/s)" and "error vs cycle (%)" in cpg[0]
    assert [r[0] for r in cpg[1:]] == ["10.0", "17.5", "25.0"] and cpg[1][1] == fmt_num(10 / 2.4, 4)
    assert cpg[1][cpg[0].index("progress return")] == "1,013 ± 32"  # 1000, 1013, 1026: t(2) = 4.303
    assert text.count("± : half-width of the 95 % t-interval of the mean over 3 reset seeds (0, 1, 2), 200 steps") \
        == 3
    mlp = text[text.index("## ant-mlp"):text.index("## The thesis")]
    assert "— : no oscillator" in mlp and "— : undefined: the robot did not move forward" in mlp
    assert "falls" in cpg[0] and "1 of 3" in text  # the cvae's fall at omega 25
    claims = text[text.index("## The thesis"):text.index("## Figures")]
    verdicts = [line for line in claims.splitlines() if "**" in line]
    assert verdicts and all("9 episodes" in v and "3 reset seeds x 200 steps" in v for v in verdicts)


def test_number_formatting():
    assert fmt_num(1370.4) == "1,370" and fmt_num(-1234.6) == "-1,235" and fmt_num(12.14) == "12.1"
    assert fmt_num(0.90012) == "0.900" and fmt_num(1234567.0) == "1,234,567"
    assert fmt_ci(1370.6, 12.3) == "1,371 ± 12" and fmt_ci(12.14, 0.24) == "12.1 ± 0.2"
    assert fmt_ci(2100.0, 160.0) == "2,100 ± 160" and fmt_ci(0.9, 0.017) == "0.900 ± 0.017"
    assert fmt_ci(4.14, 0.0001) == "4.14 ± <0.01" and fmt_ci(5.0, 0.0) == "5.00"
    assert fmt_pct(0.000651) == "0.065 %" and fmt_pct(0.5) == "50 %"
    for nan in (float("nan"), None, float("inf")):
        assert fmt_num(nan) == "—" and fmt_pct(nan) == "—" and fmt_ci(nan, 1.0) == "—"
    assert fmt_ci(3.0, float("nan")) == "3.00"  # a single value: no interval
    assert fmt_num(-0.0001, 2) == "-0.00010" and report._fixed(-0.0001, 2) == "0.00"  # no "-0.00"


def test_a_controller_has_one_colour_in_every_figure(monkeypatch, tmp_path):
    names = ["cpg-thesis", "ant-mlp", "ant-cvae"]
    colors = plots.controller_colors(names)
    assert colors == plots.controller_colors(reversed(names)) == plots.controller_colors(names + ["ant-mlp"])
    assert len(set(colors.values())) == 3
    assert len(set(plots.controller_colors([f"c{i}" for i in range(14)]).values())) == 14
    seen, real_save = {}, plots.save

    def save(fig, path, **kw):  # the colours each figure gives each controller: legend entries and gait bars
        got = seen.setdefault(os.path.basename(path), {})
        for leg in fig.legends:
            for h, t in zip(leg.legend_handles, leg.get_texts()):
                name = t.get_text().split(" ")[0]
                if name in colors:
                    got[name] = plots.matplotlib.colors.to_hex(h.get_color())
        gait = re.fullmatch(r"gait_(.+)_omega[0-9.]+\.png", os.path.basename(path))
        if gait:
            got[gait[1]] = plots.matplotlib.colors.to_hex(fig.axes[0].collections[0].get_facecolor()[0])
        real_save(fig, path, **kw)

    monkeypatch.setattr(plots, "save", save)
    build_report(synthetic_entries(), str(tmp_path))
    assert {"progress_vs_omega.png", "torque_vs_omega.png", "gait_frequency.png", "power_vs_progress.png",
            "gait_cpg-thesis_omega10.png", "gait_cpg-thesis_omega25.png"} <= set(seen)
    for fig, got in seen.items():
        assert got and all(colors[n] == c for n, c in got.items()), fig
    assert all(set(seen[f]) == set(names) for f in ("progress_vs_omega.png", "power_vs_progress.png"))


def test_gait_diagrams_are_named_by_controller_and_replace_index_named_ones(synthetic):
    out, _, data = synthetic
    assert (out / "gait_cpg-thesis_omega10.png").exists() and (out / "gait_cpg-thesis_omega25.png").exists()
    assert not (out / "gait_0_omega10.png").exists() and (out / "gait_7_omega10.png").exists()
    assert "gait_cpg-thesis_omega10.png" in data["figures"]
    assert "No gait diagrams for ant-cvae, ant-mlp" in (out / "report.md").read_text()


def _store(out, entries):
    for n, e in entries.items():
        write_csv(e["records"], os.path.join(out, f"eval_{n}.csv"))


def test_rebuild_from_stored_csvs_gives_the_same_tables(synthetic, tmp_path):
    out, entries, _ = synthetic
    d = tmp_path / "rep"
    shutil.copytree(out, d)
    _store(d, entries)
    before = (d / "report.md").read_text()
    rebuild_report(str(d))
    after = (d / "report.md").read_text()
    assert after.split("## Figures")[0] == before.split("## Figures")[0]
    assert "gait_cpg-thesis_omega10.png" in after and "rebuilding from the stored CSVs does not redraw" in after


@pytest.mark.parametrize("stored", ZOO_REPORTS, ids=os.path.basename)
def test_rebuild_of_the_stored_zoo_report_is_byte_identical_twice(tmp_path, stored):
    d = tmp_path / "zoo-report"
    shutil.copytree(stored, d)
    rebuild_report(str(d))
    first = (d / "report.md").read_bytes()
    data = json.loads((d / "report.json").read_text())
    rebuild_report(str(d))
    assert (d / "report.md").read_bytes() == first
    rel = os.path.relpath(stored, ROOT)
    with open(os.path.join(stored, "report.md"), "rb") as f:
        assert f.read() == first, f"{rel} is stale: python scripts/report.py --rebuild --out {rel}"
    assert sorted(data["controllers"]) == sorted(f[5:-4] for f in os.listdir(d) if f.startswith("eval_"))
    assert all(os.path.exists(d / f) for f in data["figures"])
    prov = data["provenance"]  # what simulated it, rerunnable into the same folder
    assert prov["command"].startswith("python scripts/report.py ") and prov["command"].endswith(f"--out {rel}")
    assert set(prov["libraries"]) >= {"torch", "pybullet"} and re.fullmatch(r"[0-9a-f]{40}", prov["git_commit"])


@pytest.mark.parametrize("stored", ZOO_REPORTS, ids=os.path.basename)
def test_every_table_of_the_stored_zoo_report_renders(stored):
    with open(os.path.join(stored, "report.md")) as f:
        text = f.read()
    found = tables(text)
    assert len(found) >= 9
    assert not re.search(r"\bnan\b|e\+0\d|continuous/none", text)


def test_rebuild_refuses_what_it_cannot_rebuild(synthetic, tmp_path):
    with pytest.raises(CpgbenchError, match="nothing to rebuild"):
        rebuild_report(str(tmp_path))
    out, entries, _ = synthetic
    d = tmp_path / "rep"
    shutil.copytree(out, d)
    with pytest.raises(CpgbenchError, match="eval_cpg-thesis.csv not found"):
        rebuild_report(str(d))
    _store(d, entries)
    data = json.loads((d / "report.json").read_text())
    del data["controllers"]["ant-mlp"]["control"]
    (d / "report.json").write_text(json.dumps(data))
    with pytest.raises(CpgbenchError, match="ant-mlp has no control"):
        rebuild_report(str(d))


def test_the_rebuild_command(synthetic, tmp_path):
    out, entries, _ = synthetic
    d = tmp_path / "rep"
    shutil.copytree(out, d)
    _store(d, entries)
    p = run_script("report.py", "--rebuild", "--out", d)
    assert p.returncode == 0, p.stderr
    assert p.stdout.startswith("# Side-by-side report") and "does not redraw them" in p.stdout
    p = run_script("report.py", "--rebuild", "--out", d, "--cpgs", "x.json")
    assert p.returncode == 2 and p.stderr.startswith("error: --rebuild reads its controllers") and \
        len(p.stderr.strip().splitlines()) == 1


PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.mark.sim
def test_rebuild_with_redraw_gaits_runs_the_diagrams_episodes_again_and_checks_them(tmp_path):
    d = tmp_path / "rep"  # a tiny report: a CPG and a learned policy of the zoo, 2 omegas x 2 reset seeds x 40 steps
    p = run_script("report.py", "--cpgs", os.path.join(ROOT, "zoo", "cpg-thesis", "cpg.json"), "--checkpoints",
                   os.path.join(ROOT, "zoo", "ant-mlp", "checkpoint.pt"), "--omegas", 10, 25, "--seeds", 2,
                   "--steps", 40, "--workers", 0, "--out", d)
    assert p.returncode == 0, p.stderr
    gaits = [f"gait_{n}_omega{w}.png" for n in ("cpg-thesis", "ant-mlp") for w in (10, 25)]
    before = (d / "report.md").read_text()
    for f in gaits:
        (d / f).write_bytes(b"old")  # as a diagram an older version drew
    rebuild_report(str(d))  # without the flag: kept, and said so
    assert all((d / f).read_bytes() == b"old" for f in gaits)
    assert "rebuilding from the stored CSVs does not redraw" in (d / "report.md").read_text()

    p = run_script("report.py", "--rebuild", "--redraw-gaits", "--workers", 0, "--out", d)
    assert p.returncode == 0, p.stderr
    for f in gaits:
        assert (d / f).read_bytes()[:8] == PNG_MAGIC, f
    text, data = (d / "report.md").read_text(), json.loads((d / "report.json").read_text())
    assert text.split("## Figures")[0] == before.split("## Figures")[0]  # the numbers are the stored ones
    assert "does not redraw" not in text and "were drawn from their episodes run again" in text
    assert data["gaits_redrawn"] == gaits and len(data["figure_notes"]) == 1
    rebuild_report(str(d))  # a later rebuild without the flag keeps them, and says what drew them
    assert (d / "report.md").read_text() == text and json.loads((d / "report.json").read_text()) == data

    rows = (d / "eval_cpg-thesis.csv").read_text().splitlines()
    i = next(k for k, r in enumerate(rows) if r.startswith("cpg-thesis,AntBulletEnv-v0,25.0,0,"))
    cells = rows[i].split(",")
    cells[5] = repr(float(cells[5]) * (1 + 1e-5))  # progress_return: no longer the episode the sim gives
    rows[i] = ",".join(cells)
    (d / "eval_cpg-thesis.csv").write_text("\n".join(rows) + "\n")
    drawn = {f: (d / f).read_bytes() for f in gaits}
    (d / "gait_ant-mlp_omega10.png").write_bytes(b"old")
    p = run_script("report.py", "--rebuild", "--redraw-gaits", "--workers", 0, "--out", d)
    err = p.stderr.strip().splitlines()[-1]  # after the progress bar: one line
    assert p.returncode == 2 and err.startswith("error: cpg-thesis at omega 25: the episode run again"), p.stderr
    assert "eval_cpg-thesis.csv" in err and "nothing redrawn" in err and p.stderr.count("error:") == 1
    assert (d / "gait_ant-mlp_omega10.png").read_bytes() == b"old"  # refused before drawing anything
    assert all((d / f).read_bytes() == drawn[f] for f in gaits if f != "gait_ant-mlp_omega10.png")
    p = run_script("report.py", "--redraw-gaits", "--out", d)
    assert p.returncode == 2 and "--redraw-gaits goes with --rebuild" in p.stderr


def test_the_report_names_what_simulated_it_and_a_rebuild_keeps_it(tmp_path):
    from cpgbench.report import library_versions

    prov = {"command": "python scripts/report.py --cpgs a.json --out r", "git_commit": "0123456789abcdef",
            "machine": "x86_64 2 cpus", "python": "3.11.7", "date": "2026-01-01T00:00:00+0000",
            "libraries": library_versions()}
    assert set(prov["libraries"]) == {"torch", "numpy", "pybullet", "gymnasium"}
    assert prov["libraries"]["numpy"] == np.__version__
    entries = synthetic_entries()
    build_report(entries, str(tmp_path), provenance=prov)
    _store(tmp_path, entries)
    head = (tmp_path / "report.md").read_text().split("## Summary")[0]
    assert "`python scripts/report.py --cpgs a.json --out r` at commit 0123456" in head
    assert f"numpy {np.__version__}" in head and "x86_64 2 cpus" in head
    rebuild_report(str(tmp_path))
    assert json.loads((tmp_path / "report.json").read_text())["provenance"] == prov
    assert (tmp_path / "report.md").read_text().split("## Summary")[0] == head
    build_report(entries, str(tmp_path))  # none given (an older report.json): no line, nothing invented
    assert "Simulated by" not in (tmp_path / "report.md").read_text()


def test_the_zoo_claims_quote_the_stored_report():
    """zoo/README.md's power-efficiency row quotes the report's numbers: regenerating the report changes them,
    and this fails until the row is updated."""
    data = json.loads(open(os.path.join(ZOO_REPORT, "report.json")).read())
    eff = {c["cpg"]: c for c in data["claims"]
           if c["learned"] == "ant-cvae4-clock" and "power_per_progress" in c}
    learned = [fmt_num(eff["cpg-thesis"][k][0]) for k in ("power_per_progress", "cost_of_transport")]
    assert learned == [fmt_num(eff["cpg-angular"][k][0]) for k in ("power_per_progress", "cost_of_transport")]
    faithful, angular = ([fmt_num(eff[n][k][1]) for k in ("power_per_progress", "cost_of_transport")]
                         for n in ("cpg-thesis", "cpg-angular"))
    row = next(line for line in open(os.path.join(ROOT, "zoo", "README.md"))
               if line.startswith("| The learned policy is more power-efficient"))
    assert (f"{learned[0]} W per unit and CoT {learned[1]}, against {faithful[0]} and {faithful[1]} for the "
            f"faithful CPG and {angular[0]} and {angular[1]} for the angular one") in row
    hc = json.loads(open(os.path.join(ROOT, "zoo", "report-halfcheetah", "report.json")).read())
    c = next(c for c in hc["claims"] if c["learned"] == "hc-cvae-default" and "power_per_progress" in c)
    (lp, cp), (lc, cc) = ([fmt_num(v) for v in c[k]] for k in ("power_per_progress", "cost_of_transport"))
    want = f"[hc-cvae-default](hc-cvae-default/) {lp} W per unit and CoT {lc} against {cp} and {cc} for the bound"
    assert want in row
    assert c["verdict"] == "supported" and "HalfCheetah: supported for the default procedure's CVAE" in row
    b = next(c for c in hc["claims"] if c["learned"] == "hc-cvae-beta3" and "power_per_progress" in c)
    assert b["verdict"] == "not supported" and "not for the beta-3 CVAE" in row
    assert f"uses more: {fmt_num(b['power_per_progress'][0])} and {fmt_num(b['cost_of_transport'][0])}" in row
    prog = {n: np.mean([float(r["progress_return"]) for r in csv.DictReader(
        open(os.path.join(ROOT, "zoo", "report-halfcheetah", f"eval_{n}.csv")))])
        for n in ("hc-cvae-beta3", "cpg-halfcheetah-thesis")}
    assert (f"(progress return {fmt_num(prog['hc-cvae-beta3'])} against the CPG's "
            f"{fmt_num(prog['cpg-halfcheetah-thesis'])})") in row


def test_gait_diagram_limbs_say_where_each_foot_is():
    from cpgbench.robots import ANT, HALF_CHEETAH

    ant = report.limb_labels(ANT.env_id, ANT.limb_names)
    assert ant[ANT.limb_names.index("front_right_foot")].startswith("LH leg")  # the stock name misleads
    assert report.limb_labels(HALF_CHEETAH.env_id, HALF_CHEETAH.limb_names) == ["front foot (ffoot)",
                                                                               "back foot (bfoot)"]
    assert report.limb_labels("Other-v0", ["a", "b"]) == ["a", "b"]


@pytest.mark.parametrize("out", ["zoo/report", "runs/report", "runs/studies/report", "zoo", "./runs/r/"])
def test_the_provenance_line_links_design_md_from_the_folder_the_report_was_written_to(out):
    from cpgbench.io import ROOT

    got = report._design_link({"command": f"python scripts/report.py --seeds 3 --out {out}"})
    link = re.fullmatch(r"\[docs/design\.md\]\((.+)#reproducibility\)", got)
    assert link, got
    assert os.path.isfile(os.path.normpath(os.path.join(ROOT, out, link.group(1))))


@pytest.mark.parametrize("command", ["python scripts/report.py --out /elsewhere/r", "python scripts/report.py",
                                     "python scripts/report.py --out ../r", "python scripts/report.py --out"])
def test_a_report_written_outside_the_repository_names_design_md_without_a_dead_link(command):
    got = report._design_link({"command": command})
    assert "](" not in got and "design.md" in got


def test_the_zoo_gain_study_claims_quote_the_stored_summary():
    """zoo/README.md's HalfCheetah gain-study numbers are those of zoo/gain-study-halfcheetah/summary.json."""
    with open(os.path.join(ROOT, "zoo", "gain-study-halfcheetah", "summary.json")) as f:
        ctrls = json.load(f)["controllers"]
    cpg, cvae = ctrls["cpg-halfcheetah-thesis"]["by_omega"], ctrls["cvae"]["by_omega"]
    assert list(cpg) == list(cvae) == ["10.0", "15.0", "20.0", "25.0"]

    def band(by, end):
        return " / ".join(f"{by[w]['scales_keeping_80pct'][end]:.2g}x" for w in by)

    weak = max(x for d in cvae.values() for k, x in d["relative_progress_by_scale"].items() if float(k) < 0.5)
    text = open(os.path.join(ROOT, "zoo", "README.md")).read()
    row = next(line for line in text.splitlines() if line.startswith("| The CPG's performance varies drastically"))
    for where in (row, text):
        assert f"from {band(cpg, 0)} up to {band(cpg, 1)}" in where
        assert f"from 1x up to {band(cvae, 1)}" in where and f"at most {100 * weak:.0f} % at 0.46x and below" in where
    assert all(d["scales_keeping_80pct"][0] == 1.0 for d in cvae.values())
