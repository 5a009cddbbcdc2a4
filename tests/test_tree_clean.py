"""The tracked tree speaks of the product and its research, not of how it was developed: no file's bytes and no
path number a work session or an issue or speak of the machine it was made on, and none holds an absolute path
of that machine (a stored path is written relative to the repository, so that it names the file on any
checkout)."""

import os
import re
import subprocess

import pytest

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")

# built from pieces, so that this file does not match itself
_S, _I, _V = "sess" + "ions?", "iss" + "ue", "this " + "vm"
PROCESS = re.compile(rb"(?<![a-z])(%s[ _-]?[0-9]|%s ?#?[0-9]|%s\b)" % (_S.encode(), _I.encode(), _V.encode()), re.I)
MACHINE = re.compile(b"(?<![\\w.])/(" + b"|".join(p.encode() for p in ("wo" + "rk", "ro" + "ot", "t" + "mp")) + b")/")


def _tracked() -> list[str]:
    try:
        p = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, timeout=60)
    except (OSError, subprocess.SubprocessError):
        pytest.skip("git is not available")
    if p.returncode != 0:
        pytest.skip("not a git checkout")
    return [f for f in p.stdout.decode().split("\0") if f and os.path.isfile(os.path.join(ROOT, f))]


def _hits(pattern: re.Pattern, data: bytes) -> list[str]:
    return sorted({m.group(0).decode(errors="replace") for m in pattern.finditer(data)})


def test_the_patterns_catch_what_they_are_for():
    for bad in (b"in sess" b"ion 12 we", b"Sess" b"ions 3-4", b"peaks_sess" b"ion7.json", b"iss" b"ue 6's bar",
                b"iss" b"ue #4", b"on th" b"is VM", b"/wo" b"rk/main/zoo", b"x /ro" b"ot/y", b'"/t' b'mp/x"'):
        assert PROCESS.search(bad) or MACHINE.search(bad), bad
    fine_words = ("a sess" "ion of training", "tiss" "ue 6", "runs/t" "mp/x", "zoo/wo" "rk/x", "the V" "M's",
                  "/nope.pt")
    for fine in (w.encode() for w in fine_words):
        assert not (PROCESS.search(fine) or MACHINE.search(fine)), fine


def test_no_tracked_path_speaks_of_the_development_process():
    bad = [f for f in _tracked() if PROCESS.search(f.encode()) or MACHINE.search(("/" + f).encode())]
    assert not bad, bad


def test_no_tracked_file_speaks_of_the_development_process_or_holds_a_machine_path():
    """Every tracked file's bytes, binary ones included (a .pt checkpoint is a zip of uncompressed pickles)."""
    found = {}
    cheap = [_S[:4].encode(), _I.encode(), _V.split()[1].encode()]  # literal scans first: most files hold none
    for f in _tracked():
        with open(os.path.join(ROOT, f), "rb") as fh:
            data = fh.read()
        low = data.lower()
        hits = _hits(PROCESS, data) if any(c in low for c in cheap) else []
        roots = [("/" + r + "/").encode() for r in ("wo" + "rk", "ro" + "ot", "t" + "mp")]
        hits += _hits(MACHINE, data) if any(r in data for r in roots) else []
        if hits:
            found[f] = hits[:5]
    assert not found, "\n".join(f"{f}: {h}" for f, h in sorted(found.items()))
