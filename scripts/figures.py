#!/usr/bin/env python
"""The thesis's figures from what the repository stores, with a manifest: Figs. 2.2 / 2.3 (Eq. 2.1's field, both
forms), 4.2 (gait frequency vs omega, one PNG per robot, from each zoo entry's eval.csv), 4.3 (encoded states:
the stored figures, or with --simulate-encoded short episodes drawn anew), 4.4 (the single-omega runs) and 4.5
(each stored gain study, from its sensitivity.csv).  Writes OUT/fig*.png and OUT/figures.json (per figure: files,
caption, command, the zoo files it read).

  python scripts/figures.py --out zoo/figures
"""

from __future__ import annotations

import argparse
import os

from cpgbench_scripts._cli import CommandParser, HelpFormatter, run

SHORT = {f"{i}": f"Fig. {i}" for i in ("2.2", "2.3", "4.2", "4.3", "4.4", "4.5")}


def make_parser() -> argparse.ArgumentParser:
    ap = CommandParser(description=__doc__, formatter_class=HelpFormatter)
    ap.add_argument("--out", default="zoo/figures", help="the figures' folder (with figures.json)")
    ap.add_argument("--zoo", default=None, help="the zoo folder (default: this checkout's zoo/)")
    ap.add_argument("--only", nargs="+", choices=list(SHORT), default=None,
                    help="draw only these figures (their manifest entries replace those of an earlier run)")
    ap.add_argument("--simulate-encoded", action="store_true",
                    help="Fig. 4.3: run one short episode per entry and omega instead of reusing the stored figures")
    ap.add_argument("--encoded-entries", nargs="+", default=None,
                    help="Fig. 4.3's zoo entries (default: the Ant CVAE family with the best worst-case progress)")
    ap.add_argument("--encoded-omegas", type=float, nargs="+", default=[10.0, 25.0],
                    help="Fig. 4.3's commanded omegas (rad/s)")
    ap.add_argument("--encoded-steps", type=int, default=500,
                    help="with --simulate-encoded: control steps per episode (0.0165 s each)")
    return ap


def simulate_encoded(zoo: str, out: str, names: list[str], omegas: list[float], steps: int) -> dict:
    """Fig. 4.3 drawn anew: scripts/plot_encoded_states.py for each entry and omega (reset seed 0), into
    OUT/fig4_3_<entry>/."""
    from cpgbench_scripts import plot_encoded_states

    from cpgbench.figures import encoded_caption
    from cpgbench.io import repo_relative

    files, inputs = [], []
    for n in names:
        ckpt = os.path.join(zoo, n, "checkpoint.pt")
        folder = os.path.join(out, f"fig4_3_{n}")
        for w in omegas:
            plot_encoded_states.main(["--checkpoint", ckpt, "--omega", f"{w:g}", "--steps", str(steps),
                                      "--out", folder])
            files.append(os.path.join(folder, f"encoded_states_omega{w:g}.png"))
        inputs += [ckpt, os.path.join(zoo, n, "config.json")]
    made_by = [f"python scripts/plot_encoded_states.py --checkpoint {repo_relative(os.path.join(zoo, n))}/"
               f"checkpoint.pt --omega W --steps {steps} --out {repo_relative(out)}/fig4_3_{n}" for n in names]
    return {"files": files, "inputs": inputs, "caption": encoded_caption(names, omegas, [steps]), "made_by": made_by}


def main(argv: list[str] | None = None) -> None:
    from cpgbench.errors import CpgbenchError
    from cpgbench.figures import FIGURE_IDS, ZOO, build, default_encoded_entries, write_manifest, zoo_entries
    from cpgbench.io import check_writable_folder, provenance

    a = make_parser().parse_args(argv)
    zoo = a.zoo or ZOO
    if not os.path.isdir(zoo):
        raise CpgbenchError(f"--zoo {zoo}: no such folder")
    if a.encoded_steps < 1:
        raise CpgbenchError(f"--encoded-steps must be >= 1, got {a.encoded_steps}")
    for n in a.encoded_entries or ():
        if not os.path.isdir(os.path.join(zoo, n)):
            raise CpgbenchError(f"--encoded-entries: no zoo entry {n!r} in {zoo}")
    check_writable_folder(a.out)
    ids = [SHORT[i] for i in a.only] if a.only else list(FIGURE_IDS)
    encoded = None
    if "Fig. 4.3" in ids:
        from cpgbench.figures import stored_encoded_entry

        entries = zoo_entries(zoo)
        if a.simulate_encoded:
            names = a.encoded_entries or default_encoded_entries(entries, zoo, [])
            encoded = simulate_encoded(zoo, a.out, names, a.encoded_omegas, a.encoded_steps)
        else:
            encoded = stored_encoded_entry(entries, zoo, a.encoded_entries, a.encoded_omegas)
    made = build(zoo, a.out, ids, encoded=encoded)
    path = write_manifest(a.out, made, provenance()["command"])
    for k, e in made.items():
        print(f"{k}: " + (", ".join(e["files"]) if e["files"] else f"missing: {e.get('missing')}"))
    print(f"wrote {path}")


def cli(argv: list[str] | None = None) -> None:
    """The console command: ``main`` with one-line errors."""
    run(main, argv)


if __name__ == "__main__":
    cli()
