# Quick start: `make demo` and `make test` from a clean clone; both create .venv if needed.
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test lint bench clean

$(BIN)/python:
	@command -v $(PYTHON) >/dev/null 2>&1 || { echo "need Python 3.11 as $(PYTHON) (set PYTHON=...)"; exit 1; }
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

# a regular (non-editable) install: the C plugin is compiled and shipped inside the package
$(STAMP): $(BIN)/python pyproject.toml CMakeLists.txt $(shell find rimp_arm controllers models scenarios -type f -not -name '*.pyc' 2>/dev/null)
	$(BIN)/python -m pip install --quiet ".[test]"
	@touch $(STAMP)

demo: $(STAMP)
	$(BIN)/rimp-arm run payload_drop --metrics out/payload_drop_metrics.json \
	  --mcap out/payload_drop.mcap --rrd out/payload_drop.rrd --plot out/payload_drop.png

test: $(STAMP)
	cd tests && ../$(BIN)/python -m pytest -q

lint: $(STAMP)
	$(BIN)/ruff check . && $(BIN)/ruff format --check .

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_plugin.py
	$(BIN)/python benchmarks/bench_loop.py

clean:
	rm -rf build out $(VENV)
