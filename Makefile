# Two entry points on a fresh machine (see README.md):
#   make demo   set up .venv, train the default variant on the point maze for a few minutes, plot it
#   make test   set up .venv and run the test suite
#   make lint   ruff check, ruff format --check and the import layers (CI runs it before the tests)
#   make mutate MODULE=sb3_shiro/hsac/segments.py   mutation testing of one module (slow; not in CI)
#   make docs   build the documentation site (docs/ -> build/docs/html) with warnings as errors, check its links
VENV ?= .venv
PYTHON ?= python3
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
# Headless MuJoCo rendering (see docs/envs/index.md: Rendering headless)
export MUJOCO_GL ?= egl
DEMO_DIR ?= runs/demo
DEMO_STEPS ?= 30000
# where torch comes from: empty for pip's configured index; https://download.pytorch.org/whl/cpu for the CPU
# build where that index serves CUDA builds (PyPI's Linux torch is a CUDA build of several GB)
TORCH_INDEX ?=

DOCS_OUT ?= build/docs/html

.PHONY: demo test lint docs mutate setup clean

setup: $(STAMP)

$(STAMP): pyproject.toml constraints.txt scripts/system-deps.sh
	bash scripts/system-deps.sh
	$(PYTHON) -m venv $(VENV)
	# the CPU torch wheel first: an unpinned torch would pull a CUDA build of several GB
	$(PY) -m pip install -q -c constraints.txt $(if $(TORCH_INDEX),--index-url $(TORCH_INDEX)) torch==2.13.0
	# mujoco 4 splits into mujoco-core / mujoco-studio, which share mujoco's folder: remove them before the
	# pinned mujoco 3 goes in, or their files would shadow it in a venv made before the pin
	$(PY) -m pip uninstall -q -y mujoco-core mujoco-studio mujoco-studio-wasm 2>/dev/null || true
	# sweep: Ray, so that the tests of ablate --backend ray run; analysis: rliable for sb3_shiro.stats; docs: Sphinx
	# for make docs (dev brings Sybil, which runs the docs' code blocks in make test)
	$(PY) -m pip install -q -c constraints.txt -e ".[dev,zoo,sweep,analysis,docs]"
	touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/sb3-shiro train --env ShiroPointMaze-v0 --timesteps $(DEMO_STEPS) --net-arch 64 64 \
		--eval-freq 2000 --log-dir $(DEMO_DIR)
	$(VENV)/bin/sb3-shiro plot $(DEMO_DIR)

test: $(STAMP)
	$(PY) -m pytest -q

# what CI checks besides the tests: ruff's lint rules and its formatting (pyproject.toml [tool.ruff]), and the
# package's layers (pyproject.toml [tool.importlinter]: no import from a lower floor to a higher one, no cycle)
lint: $(STAMP)
	$(VENV)/bin/ruff check sb3_shiro tests benchmarks scripts docs/conf.py docs/_ext conftest.py
	$(VENV)/bin/ruff format --check sb3_shiro tests benchmarks scripts docs/conf.py docs/_ext conftest.py
	$(VENV)/bin/lint-imports --no-cache

# mutation testing of one core module against its own tests ([tool.sb3-shiro.mutation-tests] in pyproject.toml):
# its score (killed / generated) and its surviving mutants; see docs/development_mutation.md. One worker by
# default (MUTATE_CHILDREN=2 for two); the scratch tree is build/mutate/<module>/
MUTATE_CHILDREN ?= 1
mutate: $(STAMP)
	@test -n "$(MODULE)" || { echo "usage: make mutate MODULE=sb3_shiro/hsac/segments.py"; exit 2; }
	OMP_NUM_THREADS=1 $(PY) scripts/mutate.py $(MODULE) --max-children $(MUTATE_CHILDREN)

# the site: every warning is an error (-W), all of them reported (--keep-going); then its internal links
docs: $(STAMP)
	$(VENV)/bin/sphinx-build -q -W --keep-going -b html docs $(DOCS_OUT)
	$(PY) scripts/check_links.py $(DOCS_OUT)

clean:
	rm -rf $(VENV) runs build
