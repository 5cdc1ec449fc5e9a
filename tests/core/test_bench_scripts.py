"""Every bench script imports (its helpers moved between modules must not leave a bench broken
until someone runs it): each one imported in one child process, nothing run (``__main__`` guards)."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
BENCH = ROOT / "bench"


def test_every_bench_script_imports():
    names = sorted(p.stem for p in BENCH.glob("*.py"))
    assert "hapt_vs_vtk" in names and "rptint_bench" in names
    code = ("import importlib, sys, traceback\n"
            f"sys.path.insert(0, {str(BENCH)!r})\n"
            "bad = []\n"
            f"for n in {names!r}:\n"
            "    try:\n"
            "        importlib.import_module(n)\n"
            "    except Exception:\n"
            "        bad.append(n + ': ' + traceback.format_exc().strip().splitlines()[-1])\n"
            "print('\\n'.join(bad))\n"
            "sys.exit(1 if bad else 0)\n")
    res = subprocess.run([sys.executable, "-c", code], cwd=str(BENCH), capture_output=True,
                         text=True, timeout=300)
    assert res.returncode == 0, res.stdout + res.stderr
