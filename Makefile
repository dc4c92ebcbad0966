# mmvs_drake: the two commands of the quick start are `make demo` and `make test`.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
NOTEBOOK_STAMP := $(VENV)/.installed-notebook

.PHONY: demo test test-all lint format bench notebook clean

# setuptools tells every editable install of a package that is not under src/ that "folders
# in your working directory with the same name as your package ... may take precedence" (pip
# >= 26 prints it as a 10-line warning). Here that folder is the installed package itself,
# so the notice says nothing: EDITABLE_QUIET filters that one message by its first words.
EDITABLE_QUIET := PYTHONWARNINGS="ignore:Editable installation."

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(EDITABLE_QUIET) $(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

# The main job: the paper's two experiments end to end (results in results/).
demo: $(STAMP)
	$(BIN)/mmvs run experiment1
	$(BIN)/mmvs run experiment2

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

# pytest-xdist's workers: one per core of the 2-core reference machine; a module's tests
# stay on one worker (their fixtures' simulations are shared). `make test WORKERS=auto`
# uses every core of a larger machine, `WORKERS=0` runs in this process.
WORKERS ?= 2
PYTEST := $(BIN)/python -m pytest -q -n $(WORKERS) --dist loadfile

# Everything but the long runs: the full-length rendered experiments, the fault catalogue
# on every robot, the soaks (the README says how long each takes).
test: lint
	$(PYTEST) -m "not long"

# Every test, the long ones too: the fault catalogue (32 cases) on each shipped robot
# (what CI runs).
test-all: lint
	$(PYTEST)

format: $(STAMP)
	$(BIN)/ruff format .
	$(BIN)/ruff check --fix .

bench: $(STAMP)
	$(BIN)/mmvs bench

# JupyterLab on notebooks/ (installs the `notebook` extra into .venv once). Jupyter
# refuses to start as root unless told to: JUPYTER_ARGS adds --allow-root for root.
JUPYTER_ARGS ?= $(if $(filter 0,$(shell id -u)),--allow-root)
$(NOTEBOOK_STAMP): $(STAMP)
	$(EDITABLE_QUIET) $(BIN)/python -m pip install --quiet -e '.[dev,notebook]'
	touch $(NOTEBOOK_STAMP)

notebook: $(NOTEBOOK_STAMP)
	cd notebooks && $(abspath $(BIN))/python -m jupyterlab $(JUPYTER_ARGS)

clean:
	rm -rf $(VENV) results .pytest_cache .ruff_cache
