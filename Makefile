# battery-adv-env: two commands on a fresh machine.
#   make demo   create .venv, install, run the paper reproduction
#   make test   create .venv, install, lint + format check + type check + docs build + tests + doctests
#   make docs   build the documentation site into site/ (warnings are errors); open site/index.html
SHELL := /bin/bash
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
# The real PJM data lives outside the repository (never copy it in).
export BATTERY_ADV_DATA ?= $(abspath $(CURDIR)/../shared/data/pjm)
# Multi-threaded BLAS on these small matrices is 10-100x slower on this machine.
export OPENBLAS_NUM_THREADS ?= 1
export MPLBACKEND ?= Agg
export PIP_CONSTRAINT := $(abspath constraints.txt)
# Silence the banners MkDocs' plugins print about a future MkDocs 2 (they are not build warnings).
export NO_MKDOCS_2_WARNING ?= 1
export DISABLE_MKDOCS_2_WARNING ?= true

.PHONY: demo test docs serve bench readme lint typecheck format clean install

install: $(VENV)/.installed

# torch==2.13.0 first (the CPU wheel on disk), then the package with every extra the tests need
# (pip builds the C++ kernels of the controllers on the way, about 10 s; nothing compiles later).
$(VENV)/.installed: pyproject.toml constraints.txt $(wildcard battery_adv_env/control/csrc/*)
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet torch==2.13.0
	$(BIN)/python -m pip install --quiet -e ".[rl,dask,dev,bench,docs]"
	touch $@

demo: install
	$(BIN)/battery-adv reproduce --out results

# Regenerate the README's results section and the figures it shows (docs/results/), and the
# benchmark table of the docs (docs/guide/bench.md, copied to docs/results/bench.md). The other
# generated sections: `battery-adv robustness --readme docs/robustness.md` and
# `battery-adv bench --solvers --readme docs/guide/bench.md` (see docs/guide/cli.md).
readme: install
	$(BIN)/battery-adv reproduce --out docs/results --readme README.md
	$(BIN)/battery-adv bench --readme docs/guide/bench.md > docs/results/bench.md

test: install
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/lint-imports
	@$(MAKE) --no-print-directory typecheck
	@$(MAKE) --no-print-directory docs
	$(BIN)/python -m pytest

# The site (mkdocs.yml, sources in docs/): guides, the API reference generated from the packages'
# __all__, the examples gallery (each script run with its QUICK arguments) and the results pages
# generated from docs/results/. --strict: any warning (a broken link or reference) fails the build.
docs: install
	$(BIN)/mkdocs build --strict

# Preview the site at http://127.0.0.1:8000 while editing.
serve: install
	$(BIN)/mkdocs serve

bench: install
	$(BIN)/battery-adv bench

lint: install
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/lint-imports

# mypy on battery_adv_env and agents ([tool.mypy] in pyproject.toml: the py.typed marker's promise).
typecheck: install
	$(BIN)/python -m mypy

format: install
	$(BIN)/ruff check --fix .
	$(BIN)/ruff format .

clean:
	rm -rf $(VENV) .pytest_cache .mypy_cache build *.egg-info site .cache
