# mmvs_drake: the two commands of the quick start are `make demo` and `make test`.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test test-all lint format bench clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

# The main job: the paper's two experiments end to end (results in results/).
demo: $(STAMP)
	$(BIN)/mmvs run experiment1
	$(BIN)/mmvs run experiment2

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

# Everything but the full-length rendered runs (about 3 min on 2 cores).
test: lint
	$(BIN)/python -m pytest -q -m "not long"

# Every test, the full-length rendered experiments too (what CI runs).
test-all: lint
	$(BIN)/python -m pytest -q

format: $(STAMP)
	$(BIN)/ruff format .
	$(BIN)/ruff check --fix .

bench: $(STAMP)
	$(BIN)/mmvs bench

clean:
	rm -rf $(VENV) results .pytest_cache .ruff_cache
