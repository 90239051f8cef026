# posetrack's front door: every target is one line; CI runs the same ones.
PY      ?= python3
VENV    ?= .venv
BIN     := $(VENV)/bin
DATA    ?= $(if $(POSETRACK_DATA),$(POSETRACK_DATA),../shared/datasets)
OUT     ?= results/demo

.PHONY: install test lint bench demo clean

$(BIN)/posetrack: pyproject.toml
	$(PY) -m venv $(VENV) && $(BIN)/pip install -q --upgrade pip && $(BIN)/pip install -q -e '.[dev]' && touch $@

install: $(BIN)/posetrack  ## virtual environment + editable install + dev tools

test: install  ## the whole test suite
	$(BIN)/pytest -q

lint: install  ## ruff + mypy
	$(BIN)/ruff check posetrack cli tests benchmarks && $(BIN)/mypy

bench: install  ## benchmarks, figures in results/bench/*.json
	$(BIN)/python benchmarks/run.py --out results/bench

demo: install  ## the main job end to end
	BIN=$(BIN) OUT=$(OUT) DATA=$(DATA) bash scripts/demo.sh

clean:
	rm -rf $(VENV) .pytest_cache .mypy_cache .ruff_cache
