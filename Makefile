# posetrack's front door: every target is one line; CI runs the same ones.
PY      ?= python3
VENV    ?= .venv
BIN     := $(VENV)/bin
DATA    ?= $(if $(POSETRACK_DATA),$(POSETRACK_DATA),../shared/datasets)
# output folder of `make demo` (results/demo) and of `make demo-quick` (results/demo-quick);
# OUT=DIR on the command line (or in the environment) is the folder of either, as given
OUT     ?= results/demo
QUICK_OUT = $(if $(filter file,$(origin OUT)),results/demo-quick,$(OUT))
# worker processes of the demo (empty: one per core)
JOBS    ?=

.PHONY: install test test-fast lint bench bench-accuracy bench-floors demo demo-quick baseline fetch-cmu clean

$(BIN)/posetrack: pyproject.toml
	$(PY) -m venv $(VENV) && $(BIN)/pip install -q --upgrade pip && $(BIN)/pip install -q -e '.[dev,cluster]' && touch $@

install: $(BIN)/posetrack  ## virtual environment + editable install + dev tools

test: install  ## the whole test suite (unit, realdata, e2e, fuzz and the doctests)
	$(BIN)/pytest -q

test-fast: install  ## the unit tests without the slow ones, on every core (under 30 s)
	$(BIN)/pytest -q tests/unit -m "not slow" -n auto

lint: install  ## ruff + mypy
	$(BIN)/ruff check posetrack cli tests benchmarks && $(BIN)/mypy

bench: install  ## benchmarks, figures in results/bench/*.json (parallel.json: --jobs 1 against 2)
	$(BIN)/python benchmarks/run.py --out results/bench
	POSETRACK_DATA=$(DATA) $(BIN)/python benchmarks/parallel.py --out results/bench

bench-accuracy: install  ## tracking accuracy, standard suite, seeds 0-2, three modes (results/bench/accuracy.json)
	POSETRACK_DATA=$(DATA) $(BIN)/python benchmarks/accuracy.py --out results/bench

bench-floors: install  ## error floors of the standard suite, seed 0: what each stage reaches helped by the truth (results/bench/floors.json)
	POSETRACK_DATA=$(DATA) $(BIN)/python benchmarks/floors.py --out results/bench

demo: install  ## the main job end to end: database, standard suite, tracking (3 modes), report (in OUT, default results/demo)
	BIN=$(BIN) OUT=$(OUT) DATA=$(DATA) JOBS=$(JOBS) bash scripts/demo.sh

demo-quick: install  ## the same on the quick suite (CI), in OUT (default results/demo-quick)
	BIN=$(BIN) OUT=$(QUICK_OUT) DATA=$(DATA) JOBS=$(JOBS) SUITE=quick bash scripts/demo.sh

baseline: demo-quick  ## refresh the committed baseline report of the quick suite
	mkdir -p results/baseline && cp $(QUICK_OUT)/report/report.json results/baseline/report.json

fetch-cmu: install  ## download the CMU ASF/AMC files of the standard suite into $(DATA)/cmu-mocap
	$(BIN)/posetrack datasets fetch cmu --to $(DATA)

clean:
	rm -rf $(VENV) .pytest_cache .mypy_cache .ruff_cache
