# PRT Bake: set-up, build, demo, tests. Every target installs what it needs.
#   make demo    headless bake of Suzanne under forest.exr -> out/demo.{blend,glb,png}
#   make test    build the extension, run all tests (the newest Blender, 5.3, as a module), the slow tier included
#   make test-4.5  every test again under Blender 4.5 LTS (the manifest's minimum), all but the slow tier
#   make test-5.0 / test-5.1 / test-5.2  the smoke tier (install the release, bake, relight, export, view)
#   make test-4.2  Blender 4.2 (older than the minimum) refuses the release with its own message
#   make test-slow  the slow tier alone (Cycles comparisons of 10 s and more), on the newest Blender
#   make build   dist/prt_bake-<version>.zip with Blender's extension builder (every platform's wheels)
#   make release dist/release/prt_bake-<version>-<platform>.zip, one per platform, validated, with SHA256SUMS
#   make node    the Node.js packages: the tests' glTF readers and browser driver (tests/gltf), the viewer's three.js (viewer)
#   make view    the browser viewer on 127.0.0.1 (viewer/; FILE=out/demo.glb opens that file)
#   make viewer-figure  docs/viewer.png: the demo's Suzanne in the browser viewer beside Blender's render
#   make figure7 docs/figure7.png: the seed's Figure 7 (three PRT bakes of Suzanne and Cycles)
#   make accuracy  docs/accuracy.{csv,png,md}: error against time (renders missing Cycles references first)
#   make bench   benchmarks on the newest Blender (tests/bench: SH core, bake, live relight, each order's storage and relight, modifiers, the viewer in Chromium), printed and written to tests/bench/results
#   make docs    the manual as a site: out/docs/index.html (Sphinx; every warning, a broken link among them, fails)
#   make lint    ruff (pyproject.toml), mypy on the typed core prt/, and the pins (embreex, bpy, numpy)

# The Blenders tested, each as a module (bpy) in a venv of its own, set up from
# tests/requirements-<minor>.txt by tests/scripts/venv.sh (which finds the CPython its first
# line names: 3.11 for 4.2-5.0, 3.13 for 5.1-5.3). Adding the next Blender:
# docs/development.md, "Blender versions".
NEWEST := 5.3
MINIMUM := 4.5
SMOKE := 5.0 5.1 5.2
VENV ?= .venv
PY := $(VENV)/bin/python
VERSION := $(shell sed -n 's/^version = "\(.*\)"/\1/p' blender_manifest.toml)
ZIP := dist/prt_bake-$(VERSION).zip
# One pin each: the manifest's wheels name the embreex and xatlas versions; the requirements
# files are checked against them (tests/scripts/check_pins.py, in make lint).
wheel_pin = $1==$(shell sed -n 's|.*wheels/$1-\([^-]*\)-.*|\1|p' blender_manifest.toml | head -n 1)
BUNDLED := $(call wheel_pin,embreex) $(call wheel_pin,xatlas)
# pip platform tags of the manifest's wheels (linux-x64, macos-arm64, macos-x64, windows-x64),
# each for the two CPythons Blender bundles (3.11: 4.5-5.0; 3.13: 5.1-5.3). Linux asks for
# manylinux_2_28 (embreex's) and manylinux2014 (xatlas's): pip does not take the older tag
# for the newer one.
WHEEL_PLATFORMS := manylinux_2_28_x86_64,manylinux2014_x86_64 macosx_13_0_arm64 macosx_13_0_x86_64 win_amd64
WHEEL_PYTHONS := 3.11 3.13
# pytest is rooted in tests/ (tests/pytest.ini): the repository root is the add-on package.
# Its `pythonpath` is the tests' one import path; scripts run with the same as PYTHONPATH.
PYTEST := -m pytest -c tests/pytest.ini --rootdir tests -q
HELPERS := $(CURDIR):$(CURDIR)/tests/core:$(CURDIR)/tests/blender:$(CURDIR)/tests/scripts:$(CURDIR)/tests/bench
SCRIPT := PYTHONPATH=$(HELPERS) $(PY)
# The glTF export tests read the files with Node.js packages (the Khronos validator, gltf-transform).
NODE_STAMP := tests/gltf/node_modules/.installed
VIEWER_STAMP := viewer/node_modules/.installed
SOURCES := $(shell find __init__.py blender_manifest.toml LICENSE README.md prt operators panels -name '*.py' -o -name '*.toml' -o -name LICENSE -o -name README.md)

.PHONY: chromium view viewer-figure all demo test test-core test-blender test-slow test-4.2 test-$(MINIMUM) $(addprefix test-,$(SMOKE)) build release wheels bench clean venv node figure7 accuracy lint docs
all: test

# The venv and test-<minor> rules name prerequisites from the target.
.SECONDEXPANSION:

# .venv is the newest Blender's; .venv<minor without the dot> each other's (.venv45, .venv51,
# ...), each set up from its own requirements file. VENV= names another venv for the
# targets that run scripts (`make bench VENV=.venv45`: Blender 4.5).
minor_of = $(shell echo $1 | sed 's/^\(.\)/\1./')
.venv/.installed: tests/requirements-$(NEWEST).txt tests/scripts/venv.sh
	bash tests/scripts/venv.sh $(NEWEST) .venv
.venv%/.installed: tests/requirements-$$(call minor_of,$$*).txt tests/scripts/venv.sh
	bash tests/scripts/venv.sh $(call minor_of,$*) .venv$*

# For .ci/run: `make -s print-SMOKE`.
print-%:
	@echo $($*)

venv: $(VENV)/.installed

$(NODE_STAMP): tests/gltf/package.json tests/gltf/package-lock.json
	npm ci --prefix tests/gltf --no-audit --no-fund
	touch $@

node: $(NODE_STAMP) $(VIEWER_STAMP)

$(VIEWER_STAMP): viewer/package.json viewer/package-lock.json
	npm ci --prefix viewer --no-audit --no-fund
	touch $@

# Headless Chromium for the viewer's tests: the system's, or apt-get's (never a download).
chromium:
	@bash tests/scripts/ensure_chromium.sh

# The browser viewer on 127.0.0.1 (prints the URL); FILE=some.glb opens it.
view: $(VIEWER_STAMP)
	node viewer/serve.mjs $(FILE)

wheels/.downloaded: blender_manifest.toml | $(VENV)/.installed
	mkdir -p wheels
	for py in $(WHEEL_PYTHONS); do for p in $(WHEEL_PLATFORMS); do \
	  $(VENV)/bin/pip download -q --disable-pip-version-check --only-binary=:all: --no-deps \
	    --python-version $$py --implementation cp --platform $$(echo $$p | sed 's/,/ --platform /g') \
	    -d wheels $(BUNDLED) || exit 1; \
	done; done
	$(PY) tests/scripts/check_wheels.py
	touch $@

wheels: wheels/.downloaded

# The viewer's page and what bundles it into viewer/site/ (the zip carries that copy).
VIEWER_SOURCES := viewer/index.html $(wildcard viewer/src/*.js) viewer/src/relight.wasm tests/scripts/bundle_viewer.py

$(ZIP): wheels/.downloaded $(SOURCES) $(VIEWER_STAMP) $(VIEWER_SOURCES)
	mkdir -p dist
	$(PY) tests/scripts/build_extension.py --output $(ZIP)

build: $(ZIP)

release: wheels/.downloaded $(SOURCES) $(VIEWER_STAMP) $(VIEWER_SOURCES)
	$(PY) tests/scripts/release.py

# demo.py needs no PYTHONPATH: it is self-contained, as a pipeline would run it.
demo: $(VENV)/.installed
	$(PY) tests/scripts/demo.py --output out

test-core: $(VENV)/.installed
	$(PY) $(PYTEST) tests/core

# The newest Blender runs every test, the slow tier (Cycles comparisons of 10 s and more)
# among them; docs/development.md says what each tier costs.
TEST_DEPS := $(ZIP) $(NODE_STAMP) $(VIEWER_STAMP) chromium
test-blender: $(VENV)/.installed .venv$(subst .,,$(MINIMUM))/.installed $(TEST_DEPS)
	PRT_ZIP=$(abspath $(ZIP)) PRT_MINIMUM_PYTHON=$(MINIMUM_PY) $(PY) $(PYTEST) tests/blender

# test_across_versions carries a .blend between the minimum and the newest: both venvs.
MINIMUM_PY := $(abspath .venv$(subst .,,$(MINIMUM))/bin/python)
test: $(VENV)/.installed .venv$(subst .,,$(MINIMUM))/.installed $(TEST_DEPS)
	PRT_ZIP=$(abspath $(ZIP)) PRT_MINIMUM_PYTHON=$(MINIMUM_PY) $(PY) $(PYTEST) tests/core tests/blender

test-slow: $(VENV)/.installed $(TEST_DEPS)
	PRT_ZIP=$(abspath $(ZIP)) $(PY) $(PYTEST) -m slow tests/blender

# The minimum: every test but the slow tier (the core too: it runs on that Blender's numpy, 1.26).
test-$(MINIMUM): .venv$(subst .,,$(MINIMUM))/.installed $(TEST_DEPS)
	PRT_ZIP=$(abspath $(ZIP)) .venv$(subst .,,$(MINIMUM))/bin/python $(PYTEST) -m "not slow" tests/core tests/blender

# Every minor between the minimum and the newest: the smoke tier.
$(addprefix test-,$(SMOKE)): test-%: .venv$$(subst .,,%)/.installed $(TEST_DEPS)
	PRT_ZIP=$(abspath $(ZIP)) .venv$(subst .,,$*)/bin/python $(PYTEST) -m smoke tests/blender

# Older than the minimum: Blender refuses the zip (tests/blender/test_minimum.py).
test-4.2: .venv42/.installed $(ZIP)
	PRT_ZIP=$(abspath $(ZIP)) .venv42/bin/python $(PYTEST) -p no:cacheprovider tests/blender/test_minimum.py

lint: $(VENV)/.installed
	$(VENV)/bin/ruff check .
	$(VENV)/bin/mypy
	$(PY) tests/scripts/check_pins.py

# The manual: docs/ (Sphinx + MyST Markdown, docs/conf.py) -> out/docs/index.html. The panel
# pictures and docs/reference/ (the RNA, glTF, API and troubleshooting pages) are generated
# first; -W makes every warning fail the build, a broken link or anchor among them.
$(VENV)/.docs-installed: docs/requirements.txt | $(VENV)/.installed
	$(VENV)/bin/pip install -q --disable-pip-version-check -r docs/requirements.txt
	touch $@

docs: $(VENV)/.installed $(VENV)/.docs-installed
	if [ -f tests/scripts/draw_panels.py ]; then $(SCRIPT) tests/scripts/draw_panels.py docs/images/panel; fi
	$(SCRIPT) tests/scripts/gen_docs.py docs/reference
	$(VENV)/bin/sphinx-build -W --keep-going -n -q -b html docs out/docs

out/demo.glb out/demo.blend:
	$(MAKE) demo

viewer-figure: $(VENV)/.installed $(NODE_STAMP) $(VIEWER_STAMP) chromium out/demo.glb out/demo.blend
	$(SCRIPT) tests/scripts/viewer_figure.py --demo out --output docs/viewer.png

figure7: $(VENV)/.installed
	$(SCRIPT) tests/scripts/figure7.py --output docs/figure7.png

accuracy: $(VENV)/.installed
	$(SCRIPT) tests/bench/accuracy.py references
	$(SCRIPT) tests/bench/accuracy.py report

# On the newest Blender (.venv); another one's venv with VENV=, e.g. `make bench VENV=.venv45`.
bench: $(VENV)/.installed
	@$(PY) -c "import importlib.metadata as m; print('== make bench on Blender', m.version('bpy'), 'as a module ($(VENV))')"
	$(SCRIPT) tests/bench/sh_bench.py
	$(SCRIPT) tests/bench/bake_bench.py
	$(SCRIPT) tests/bench/relight_bench.py
	$(SCRIPT) tests/bench/orders_bench.py
	$(SCRIPT) tests/bench/texel_bench.py
	$(SCRIPT) tests/bench/lamp_bench.py
	$(SCRIPT) tests/bench/probes_bench.py
	$(SCRIPT) tests/bench/shape_keys_bench.py
	$(SCRIPT) tests/bench/modifiers_bench.py
	$(SCRIPT) tests/bench/principled_bench.py
	$(SCRIPT) tests/bench/face_planes_bench.py
	$(SCRIPT) tests/bench/world_bench.py
	$(SCRIPT) tests/bench/moves_bench.py
	$(SCRIPT) tests/bench/viewer_bench.py

clean:
	rm -rf dist out wheels
