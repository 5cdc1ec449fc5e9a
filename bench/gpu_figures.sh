#!/usr/bin/env bash
# GPU figures (issue 12, section 2): run on a machine with an NVIDIA GPU, headless through EGL,
# in under 5 minutes (plus up to 4 for RPTINT at the end; RPTINT=0 skips it). Needs the repository's .venv (`make venv`, plus requirements-bench.txt for
# VTK) or PYTHON pointing at an interpreter with the same packages, and the NVIDIA driver's EGL
# (libEGL_nvidia through libglvnd). Prints the card, then one JSON line per
# (mesh, image size, renderer) from bench/gpu_figures.py; also written to out/bench/gpu_figures.jsonl.
#
#   bench/gpu_figures.sh [extra arguments for bench/gpu_figures.py]
set -uo pipefail
cd "$(dirname "$0")/.."
PYTHON=${PYTHON:-.venv/bin/python}
mkdir -p out/bench .scratch/home .scratch/cache
export HOME=$PWD/.scratch/home XDG_CACHE_HOME=$PWD/.scratch/cache
export VTK_DEFAULT_OPENGL_WINDOW=vtkEGLRenderWindow
unset DISPLAY WAYLAND_DISPLAY  # headless: nothing may reach for a display server

if command -v nvidia-smi >/dev/null 2>&1; then
  nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader \
    | sed 's/^/{"bench": "gpu_figures", "nvidia_smi": "/; s/$/"}/'
fi

# The EGL device that is the GPU (device 0 is not always it when Mesa's software device is listed)
device=""
for i in 0 1 2 3; do
  r=$(GLCONTEXT_DEVICE_INDEX=$i timeout 60 "$PYTHON" -c \
      'from core.gpu import gl_info; print(gl_info()["gl_renderer"])' 2>/dev/null) || continue
  case "$r" in *llvmpipe*|*softpipe*|"") ;; *) device=$i; break ;; esac
done
if [ -z "$device" ]; then
  echo '{"bench": "gpu_figures", "error": "no GPU EGL device found (only a software renderer)"}'
  exit 2
fi
export GLCONTEXT_DEVICE_INDEX=$device VTK_DEFAULT_EGL_DEVICE_INDEX=$device

timeout 290 "$PYTHON" bench/gpu_figures.py --budget-s 240 "$@" | tee out/bench/gpu_figures.jsonl

# RPTINT beside HAPT on the same grid tetrahedralized and VTK's GPU ray caster (issue 14): the
# >= 3x goal is about a GPU, where setup and rasterisation are fixed-function. No exact reference
# (CPU, minutes); RPTINT=0 skips it.
if [ "${RPTINT:-1}" = 1 ]; then
  timeout 240 "$PYTHON" bench/rptint_bench.py --dataset neghip --no-reference | tee out/bench/gpu_rptint_neghip.json
fi
