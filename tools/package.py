"""`make package`: per-platform extension zips with the non-Blender dependencies as wheels.

1. Reads the runtime pins of requirements.txt (the block before "# Development"), less numpy,
   which Blender bundles.
2. Downloads binary wheels of each pin (and of their own dependencies, except numpy) for every
   platform of the manifest and for both of Blender's Pythons: 3.11 (Blender 4.2-5.0) and 3.13
   (Blender 5.1+). A pin with no wheel for a platform/Python is reported, not hidden.
3. Stages the extension source with a generated manifest listing the wheels
   (``build/package/src/blender_manifest.toml``; the source manifest stays wheel-free) and
   builds one zip per platform with Blender's tool (``--split-platforms``), then validates each.
Prints one JSON object: zips with their sizes, missing wheels per platform and Python, and the
pins replaced by the newest release that has a wheel there (e.g. moderngl on macos-x64).
"""
from __future__ import annotations

import argparse
import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tools"))
from blender_ext import find_blender_ext  # noqa: E402

PYTHONS = ("3.11", "3.13")
PLATFORM_TAGS = {
    "linux-x64": ["manylinux2014_x86_64", "manylinux_2_17_x86_64", "manylinux_2_28_x86_64",
                  "manylinux_2_34_x86_64", "manylinux_2_35_x86_64"],
    "windows-x64": ["win_amd64"],
    "macos-arm64": [f"macosx_{v}_0_arm64" for v in (11, 12, 13, 14)],
    "macos-x64": [f"macosx_10_{v}_x86_64" for v in (9, 13, 15)] + [f"macosx_{v}_0_x86_64" for v in (11, 12, 13)],
}
#: Dependencies of the pins that pip would also fetch (pure Python ones resolve the same everywhere).
SKIP = {"numpy"}
EXCLUDE_DIRS = {"tests", "bench", "docs", "tools", "sample_data", ".ci", ".venv", "build", "dist", "out", ".scratch"}


def runtime_pins() -> list[str]:
    pins = []
    for line in (ROOT / "requirements.txt").read_text().splitlines():
        if line.startswith("# Development"):
            break
        line = line.split("#", 1)[0].strip()
        if line and line.split("==")[0].lower() not in SKIP:
            pins.append(line)
    return pins


def download(pin: str, platform: str, python: str, dest: Path) -> tuple[list[str], str | None]:
    """Wheels of ``pin`` and its dependencies for one platform/Python: (files, error)."""
    tmp = dest / f".tmp-{platform}-{python}"
    tmp.mkdir(parents=True, exist_ok=True)
    cmd = [sys.executable, "-m", "pip", "download", "-q", "--only-binary=:all:", "-d", str(tmp),
           "--python-version", python, "--implementation", "cp", pin]
    for tag in PLATFORM_TAGS[platform]:
        cmd += ["--platform", tag]
    res = subprocess.run(cmd, capture_output=True, text=True)
    files = []
    for whl in tmp.glob("*.whl"):
        if whl.name.split("-")[0].lower() in SKIP:
            whl.unlink()
            continue
        target = dest / whl.name
        if not target.exists():
            shutil.move(str(whl), target)
        else:
            whl.unlink()
        files.append(whl.name)
    shutil.rmtree(tmp, ignore_errors=True)
    if res.returncode != 0:
        last = [ln for ln in (res.stderr or res.stdout).splitlines() if "ERROR" in ln]
        return files, (last[0] if last else "pip download failed")
    return files, None


def stage_source(stage: Path) -> None:
    if stage.exists():
        shutil.rmtree(stage)
    files = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True).stdout.split()
    for rel in files:
        if rel.split("/", 1)[0] in EXCLUDE_DIRS or "/" not in rel and rel not in ("__init__.py", "blender_manifest.toml"):
            continue
        (stage / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / rel, stage / rel)


def write_manifest(stage: Path, wheels: list[str]) -> None:
    text = (ROOT / "blender_manifest.toml").read_text()
    listing = "wheels = [\n" + "".join(f'  "./wheels/{w}",\n' for w in sorted(wheels)) + "]\n"
    text = re.sub(r"(\nplatforms = \[[^\]]*\]\n)", lambda m: m.group(1) + "\n" + listing, text, count=1)
    (stage / "blender_manifest.toml").write_text(text)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="dist")
    ap.add_argument("--cache", default="build/package/wheels")
    args = ap.parse_args(argv)
    out = ROOT / args.out
    cache = ROOT / args.cache
    cache.mkdir(parents=True, exist_ok=True)
    out.mkdir(parents=True, exist_ok=True)
    for old in out.glob("volsample-*.zip"):
        old.unlink()

    pins = runtime_pins()
    wheels: set[str] = set()
    missing: dict[str, dict[str, list[str]]] = {}
    substituted: dict[str, dict[str, list[str]]] = {}
    for platform in PLATFORM_TAGS:
        for python in PYTHONS:
            for pin in pins:
                files, err = download(pin, platform, python, cache)
                if err:  # no wheel of the pinned version: take the newest release that has one
                    name = pin.split("==")[0]
                    files, err2 = download(name, platform, python, cache)
                    if err2:
                        missing.setdefault(platform, {}).setdefault(python, []).append(f"{pin}: {err}")
                    else:
                        got = sorted(f for f in files if f.split("-")[0].lower() == name.replace("-", "_").lower())
                        substituted.setdefault(platform, {}).setdefault(python, []).append(
                            f"{pin} has no wheel; bundled {got[0] if got else name}")
                wheels.update(files)

    stage = ROOT / "build" / "package" / "src"
    stage_source(stage)
    (stage / "wheels").mkdir()
    for w in wheels:
        shutil.copy2(cache / w, stage / "wheels" / w)
    write_manifest(stage, sorted(wheels))

    tool = find_blender_ext()
    res = subprocess.run([sys.executable, tool, "build", "--source-dir", str(stage), "--output-dir", str(out),
                          "--split-platforms"], capture_output=True, text=True)
    if res.returncode != 0:
        print(res.stdout + res.stderr, file=sys.stderr)
        return 1
    zips = {}
    ok = True
    for z in sorted(out.glob("volsample-*.zip")):
        v = subprocess.run([sys.executable, tool, "validate", str(z)], capture_output=True, text=True)
        valid = v.returncode == 0 and "Success" in v.stdout
        ok &= valid
        zips[z.name] = {"bytes": z.stat().st_size, "mib": round(z.stat().st_size / 2**20, 1), "valid": valid}
    print(json.dumps({"zips": zips, "missing_wheels": missing, "substituted": substituted, "wheels": len(wheels)}, indent=1))
    return 0 if ok and zips else 1


if __name__ == "__main__":
    raise SystemExit(main())
