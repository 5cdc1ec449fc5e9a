"""Fuzzing the volume readers as a user's broken or mistaken files would (issue 17).

The corpus (``fuzz_corpus.py``: seeded truncations, byte flips, header and value edits,
decompression bombs and wrong raw options of every sample file and of the same data in every
other format) runs in worker processes (``fuzz_worker.py``), 20 cases per process, each with an
address-space limit (``resource.setrlimit``) and an alarm per case. Every case must end as a
valid volume or as a one-line VolumeError naming the file and the cause: no crash, no hang, no
blow-up (MemoryError), no unclear error. The counts are written to the test scratch folder
(``fuzz_readers.json``) and printed.
"""
from __future__ import annotations

import collections
import os
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import fuzz_corpus  # noqa: E402

WORKER = Path(__file__).resolve().parent / "fuzz_worker.py"
#: Address space a worker may map beyond what it holds after its imports (the 1 GiB bombs and the
#: 1290^3 headers do not fit; the sample files need well under 300 MB).
MEMORY = 768 << 20
CASE_SECONDS = 30.0
BAD = ("crash", "hang", "blowup", "unclear", "invalid")


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    folder = tmp_path_factory.mktemp("fuzz")
    return folder, fuzz_corpus.write_corpus(folder)


def test_corpus_is_seeded_and_covers_every_format(corpus, tmp_path):
    folder, cases = corpus
    again = fuzz_corpus.write_corpus(tmp_path / "again", bombs=False)
    labels = [(c["source"], c["mutation"]) for c in cases if not c["mutation"].startswith("bomb")]
    assert labels == [(c["source"], c["mutation"]) for c in again]
    sources = {c["source"] for c in cases}
    for name in ("spx.vtk", "tetraMesh.vtk", "hexa.vtk", "bluntfinxyz.bin", "bluntfinq.bin", "neghip.nhdr",
                 "neghip.raw"):
        assert name in sources  # every file in sample_data/
    exts = {Path(s).suffix for s in sources}
    assert {".vtk", ".bin", ".nhdr", ".raw", ".off", ".vtu", ".vti", ".nrrd", ".npz"} <= exts
    kinds = collections.Counter(c["mutation"].split(":")[0].split(" ")[0] for c in cases)
    assert kinds["truncated"] >= 3 * len(sources) and kinds["bytes"] >= 5 * len(sources)
    assert kinds["header"] >= 5 * len(sources) and kinds["bomb"] == 3 and kinds["option"] >= 5
    assert 300 <= len(cases) <= 500


def test_readers_survive_the_corpus(corpus):
    folder, cases = corpus
    env = dict(os.environ, FUZZ_MEMORY_BYTES=str(MEMORY), FUZZ_CASE_SECONDS=str(CASE_SECONDS),
               OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")
    results = fuzz_corpus.run_cases(cases, [sys.executable, str(WORKER)], env=env, workers=2,
                                    batch=20, case_seconds=CASE_SECONDS)
    assert set(results) == {c["id"] for c in cases}
    scratch = Path(os.environ.get("VOLSAMPLE_TEST_SCRATCH", folder))
    counts, bad = fuzz_corpus.summarize(cases, results, BAD, scratch / "fuzz_readers.json")
    assert not bad, "\n".join(bad)
    # the unchanged sources load, the bombs and the 1290^3 headers are refused by a size check
    assert not fuzz_corpus.unexpected(cases, results, unchanged="loaded", refused="error")
    assert counts["loaded"] >= 40 and counts["error"] >= 250


def test_worker_reports_a_crash_a_hang_and_a_blowup(tmp_path):
    """The harness itself: a worker that segfaults, sleeps past its alarm or allocates past its
    limit is counted as crash / hang / blowup, and the other cases of its batch still run."""
    good = tmp_path / "good.off"
    good.write_text("4 1\n0 0 0 0\n1 0 0 1\n0 1 0 2\n0 0 1 3\n0 1 2 3\n")
    script = tmp_path / "bad_worker.py"
    script.write_text(
        "import ctypes, json, os, resource, signal, sys, time\n"
        "sys.path.insert(0, %r)\n" % str(WORKER.parent) +
        "import fuzz_worker\n"
        "resource.setrlimit(resource.RLIMIT_AS, (fuzz_worker._vm_bytes() + (256 << 20), resource.RLIM_INFINITY))\n"
        "for line in sys.stdin:\n"
        "    c = json.loads(line)\n"
        "    print(json.dumps({'start': c['id']}), flush=True)\n"
        "    signal.alarm(2)\n"
        "    if c['id'] == 'crash': ctypes.string_at(0)\n"
        "    if c['id'] == 'hang': time.sleep(30)\n"
        "    r = fuzz_worker.run_case(c)\n"
        "    if c['id'] == 'blowup':\n"
        "        try: bytearray(1 << 30)\n"
        "        except MemoryError: r['outcome'] = 'blowup'\n"
        "    signal.alarm(0)\n"
        "    print(json.dumps(r), flush=True)\n")
    case = {"files": {"good.off": str(good)}, "load": str(good), "options": {}, "source": "x", "mutation": "y"}
    cases = [dict(case, id=i) for i in ("ok1", "crash", "ok2", "hang", "ok3", "blowup", "ok4")]
    res = fuzz_corpus.run_cases(cases, [sys.executable, str(script)], workers=1, batch=10, case_seconds=2)
    assert {k: r["outcome"] for k, r in res.items()} == {
        "ok1": "loaded", "crash": "crash", "ok2": "loaded", "hang": "hang", "ok3": "loaded",
        "blowup": "blowup", "ok4": "loaded"}
