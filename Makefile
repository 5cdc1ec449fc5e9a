# VolSample: the README's two commands are `make demo` and `make test`.
# Every target installs what it needs and is idempotent (stamps in .venv/ and build/).

PYTHON_SYS ?= $(shell command -v python3.11 || command -v python3)
VENV       := .venv
PY         := $(VENV)/bin/python
SCRATCH    := $(CURDIR)/.scratch
# Sandbox: nothing is written into the user's real Blender config or caches.
SANDBOX    := HOME=$(SCRATCH)/home XDG_CACHE_HOME=$(SCRATCH)/cache \
              XDG_CONFIG_HOME=$(SCRATCH)/config BLENDER_USER_RESOURCES=$(SCRATCH)/blender-user
EXT_ZIP    := build/ext/volsample-$(shell sed -n 's/^version = "\(.*\)"/\1/p' blender_manifest.toml).zip
SOURCES    := $(shell git ls-files '*.py' '*.toml' 'gpu_shaders/*' 2>/dev/null)

.PHONY: demo test test-core test-blender test-lts package package-check bench bench-vtk sysdeps venv ext clean

demo: sysdeps venv ext
	@mkdir -p out $(SCRATCH)/home $(SCRATCH)/cache $(SCRATCH)/config $(SCRATCH)/blender-user
	$(SANDBOX) $(PY) tools/demo.py --zip $(EXT_ZIP) --out out

test: sysdeps venv
	@mkdir -p $(SCRATCH)
	$(SANDBOX) VOLSAMPLE_STRICT_SKIPS=1 VOLSAMPLE_TEST_SCRATCH=$(SCRATCH)/tests $(PY) -m pytest tests -q -p no:cacheprovider -rs

test-core: sysdeps venv
	$(SANDBOX) VOLSAMPLE_STRICT_SKIPS=1 $(PY) -m pytest tests/core -q -p no:cacheprovider -rs

test-blender: sysdeps venv
	$(SANDBOX) VOLSAMPLE_STRICT_SKIPS=1 $(PY) -m pytest tests/blender -q -p no:cacheprovider -rs

# The Blender tests on the 4.2 LTS bpy module as well (a second venv, same pins otherwise).
VENV_LTS := .venv-lts
BPY_LTS  := 4.2.23
test-lts: sysdeps $(VENV_LTS)/.stamp
	$(SANDBOX) VOLSAMPLE_STRICT_SKIPS=1 VOLSAMPLE_TEST_SCRATCH=$(SCRATCH)/tests-lts $(VENV_LTS)/bin/python -m pytest tests/blender -q -p no:cacheprovider -rs

$(VENV_LTS)/.stamp: requirements.txt
	test -x $(VENV_LTS)/bin/python || $(PYTHON_SYS) -m venv $(VENV_LTS)
	$(VENV_LTS)/bin/python -m pip install -q --upgrade pip
	grep -v '^bpy==' requirements.txt > build/requirements-lts.txt
	$(VENV_LTS)/bin/python -m pip install -q -r build/requirements-lts.txt bpy==$(BPY_LTS)
	@touch $@

package: sysdeps venv
	$(PY) tools/package.py --out dist

# The linux-x64 release zip installed in a bpy that has nothing but numpy: its wheels must serve.
VENV_BARE := .venv-bare
package-check: package
	test -x $(VENV_BARE)/bin/python || $(PYTHON_SYS) -m venv $(VENV_BARE)
	$(VENV_BARE)/bin/python -m pip install -q $$(grep -E '^(bpy|numpy)==' requirements.txt)
	rm -rf $(SCRATCH)/bare && mkdir -p $(SCRATCH)/bare
	HOME=$(SCRATCH)/bare XDG_CACHE_HOME=$(SCRATCH)/bare/cache XDG_CONFIG_HOME=$(SCRATCH)/bare/config \
	  BLENDER_USER_RESOURCES=$(SCRATCH)/bare/blender-user \
	  $(VENV_BARE)/bin/python tools/check_release_zip.py dist/$(notdir $(basename $(EXT_ZIP)))-linux_x64.zip

# Benchmarks (docs/benchmarks.md): each run writes its JSON line to out/bench/<name>.json;
# `make bench-vtk` runs only the tables that have VTK in them, then prints their Markdown rows
# (bench/tables.py) for docs/benchmarks.md, with the load average of each run.
BENCH := $(SANDBOX) VTK_DEFAULT_OPENGL_WINDOW=vtkEGLRenderWindow $(PY)
bench-vtk: sysdeps venv $(VENV)/.bench-stamp
	@mkdir -p out/bench
	$(BENCH) bench/hapt_vs_vtk.py > out/bench/hapt_vs_vtk_bluntfin.json
	$(BENCH) bench/hapt_vs_vtk.py sample_data/spx.vtk > out/bench/hapt_vs_vtk_spx.json
	$(BENCH) bench/reference_vs_vtk.py --size 512 > out/bench/reference_vs_vtk.json
	$(BENCH) bench/load_volumes.py > out/bench/load_volumes.json
	$(BENCH) bench/rptint_bench.py --dataset neghip > out/bench/rptint_neghip.json
	$(PY) bench/tables.py out/bench

bench: bench-vtk
	$(BENCH) bench/ptint_table.py > out/bench/ptint_table.json
	$(BENCH) bench/hapt_iso_fragment.py > out/bench/hapt_iso_fragment.json
	$(BENCH) bench/hapt_stream.py > out/bench/hapt_stream.json
	$(BENCH) bench/hapt_profile.py > out/bench/hapt_profile.json
	$(BENCH) bench/rptint_bench.py --dataset synthetic --n 128 --no-reference > out/bench/rptint_gauss128.json
	$(BENCH) bench/rptint_bench.py --dataset synthetic --n 256 --no-reference > out/bench/rptint_gauss256.json
	$(BENCH) bench/rptint_profile.py > out/bench/rptint_profile.json
	$(BENCH) bench/sample_speed.py > out/bench/sample_speed.json
	$(BENCH) bench/sample_edit_speed.py > out/bench/sample_edit_speed.json
	$(PY) bench/tables.py out/bench

ext: $(EXT_ZIP)

$(EXT_ZIP): venv $(SOURCES)
	@mkdir -p build/ext
	rm -f build/ext/*.zip
	$(PY) tools/blender_ext.py build --source-dir . --output-dir build/ext
	$(PY) tools/blender_ext.py validate $(EXT_ZIP)

# Debian packages for headless OpenGL (EGL + Mesa llvmpipe).
sysdeps: build/.sysdeps-stamp
build/.sysdeps-stamp:
	@mkdir -p build
	@if ldconfig -p | grep -q 'libEGL.so.1' && ldconfig -p | grep -q 'libEGL_mesa.so.0' \
	   && ldconfig -p | grep -q 'libGL.so.1' && ls /usr/lib/*/dri/swrast_dri.so >/dev/null 2>&1; then \
	  echo "headless OpenGL libraries present"; \
	else \
	  echo "installing Debian packages for headless OpenGL"; \
	  SUDO=$$( [ "$$(id -u)" = 0 ] || echo sudo ); \
	  $$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq \
	    libegl1 libegl-mesa0 libgl1-mesa-dri libgl1; \
	fi
	@touch $@

venv: $(VENV)/.stamp
$(VENV)/.stamp: requirements.txt
	test -x $(PY) || $(PYTHON_SYS) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -r requirements.txt
	@touch $@

$(VENV)/.bench-stamp: requirements-bench.txt $(VENV)/.stamp
	$(PY) -m pip install -q -r requirements-bench.txt
	@touch $@

clean:
	rm -rf build dist out .scratch
