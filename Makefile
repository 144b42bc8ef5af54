# Quick start: `make demo` and `make test` from a clean clone; both create .venv if needed.
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test test-fast test-wheel lint docs bench clean

$(BIN)/python:
	@command -v $(PYTHON) >/dev/null 2>&1 || { echo "need Python 3.11 as $(PYTHON) (set PYTHON=...)"; exit 1; }
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

# an editable install of the working tree (scikit-build-core redirect mode): Python files,
# models and scenarios are used where they are; importing rimp_arm rebuilds the C plugin
# when its source changed. No build isolation, so the build tools live in the venv and
# the import-time rebuild finds them.
# the package's folders too: the editable install maps each module to its file, so a module
# added, moved or removed (a folder's entries change) needs a reinstall
$(STAMP): $(BIN)/python pyproject.toml CMakeLists.txt rimp_arm $(filter-out %/__pycache__/,$(wildcard rimp_arm/*/))
	$(BIN)/python -m pip install --quiet "scikit-build-core>=0.10" "mujoco==4.0.1" cmake ninja
	$(BIN)/python -m pip install --quiet --no-build-isolation -e ".[test]"
	@touch $(STAMP)

demo: $(STAMP)
	$(BIN)/rimp-arm run payload_drop --metrics out/payload_drop_metrics.json \
	  --mcap out/payload_drop.mcap --rrd out/payload_drop.rrd --plot out/payload_drop.png

test: $(STAMP)
	cd tests && ../$(BIN)/python -m pytest -q

# the edit-test loop: every test but those marked slow, on two worker processes
# (pytest-xdist; the full suite is `make test`, CI, in one process)
test-fast: $(STAMP)
	cd tests && ../$(BIN)/python -m pytest -q -m "not slow" -n 2

# the suite's fast part on a non-editable install (`pip install ".[test]"` into a venv of
# its own, as a user's install gets the package), run from the source tree's tests; CI runs
# it after `make test` (the two tests of the editable mapping skip)
WHEEL_VENV := build/wheel-venv
test-wheel:
	rm -rf $(WHEEL_VENV)
	$(PYTHON) -m venv $(WHEEL_VENV)
	$(WHEEL_VENV)/bin/python -m pip install --quiet --upgrade pip
	$(WHEEL_VENV)/bin/python -m pip install --quiet ".[test]" --config-settings=build-dir=build/wheel-build
	cd tests && ../$(WHEEL_VENV)/bin/python -m pytest -q -m "not slow" -n 2

# the pages of docs/ as a site in build/site (--strict: a warning, e.g. a broken link, fails).
# NO_MKDOCS_2_WARNING: Material's banner about its end of life (May 2027; Zensical, its
# successor, reads this mkdocs.yml) is not a warning about these pages
docs: $(STAMP)
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict --site-dir build/site

lint: $(STAMP)
	$(BIN)/ruff check . && $(BIN)/ruff format --check .

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_plugin.py
	$(BIN)/python benchmarks/bench_loop.py

clean:
	rm -rf build out $(VENV)
