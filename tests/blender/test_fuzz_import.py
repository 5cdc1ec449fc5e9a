"""The fuzz corpus (``tests/core/fuzz_corpus.py``) through File > Import in background Blender
(issue 17): each corrupted file imported by ``volsample.volume_import`` in worker processes
(``fuzz_import_worker.py``: the extension installed from its zip, an address-space limit, an
alarm per case). Every case ends as one imported object or as an error report naming the file,
with nothing left in the .blend; no crash, hang, blow-up or traceback, and Blender still works
after the last case of every worker."""
from __future__ import annotations

import itertools
import os
import sys
from pathlib import Path

import pytest

pytest.importorskip("bpy")

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "core"))
import fuzz_corpus  # noqa: E402

WORKER = Path(__file__).resolve().parent / "fuzz_import_worker.py"
MEMORY = 1 << 30
CASE_SECONDS = 45.0
BAD = ("crash", "hang", "blowup", "unclear", "leaked")


def _expressible(case) -> bool:
    """Option edits the import dialog can make (its dimensions are 0 or more; it has no origin)."""
    opts = case["options"]
    if "origin" in opts:
        return False
    return all(int(x) >= 0 for x in opts.get("dims", ()))


def test_corrupted_files_through_file_import(extension_zip, tmp_path):
    cases = [c for c in fuzz_corpus.write_corpus(tmp_path / "corpus") if _expressible(c)]
    serial = itertools.count()

    def env():
        root = tmp_path / f"blender-{next(serial)}"
        e = dict(os.environ, FUZZ_MEMORY_BYTES=str(MEMORY), FUZZ_CASE_SECONDS=str(CASE_SECONDS),
                 OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")
        for var, sub in (("HOME", "home"), ("XDG_CACHE_HOME", "cache"), ("XDG_CONFIG_HOME", "config"),
                         ("BLENDER_USER_RESOURCES", "blender-user")):
            (root / sub).mkdir(parents=True, exist_ok=True)
            e[var] = str(root / sub)
        return e

    exits: list = []
    results = fuzz_corpus.run_cases(cases, [sys.executable, str(WORKER), str(extension_zip)], env=env,
                                    workers=2, batch=90, case_seconds=CASE_SECONDS, exits=exits)
    assert set(results) == {c["id"] for c in cases}
    scratch = Path(os.environ.get("VOLSAMPLE_TEST_SCRATCH", tmp_path))
    counts, bad = fuzz_corpus.summarize(cases, results, BAD, scratch / "fuzz_import.json")
    assert not bad, "\n".join(bad)
    assert exits and all(e["alive"] and e["returncode"] == 0 for e in exits), exits
    assert not fuzz_corpus.unexpected(cases, results, unchanged="imported", refused="reported")
    assert counts["imported"] >= 40 and counts["reported"] >= 250
