# The two commands of the README: `make evaluate` (the main job) and `make test`; `make docs`
# serves the docs site.
# Each creates or refreshes .venv and installs what it needs, so on a fresh machine they are all the set-up.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP_CORE := $(VENV)/.core-installed
STAMP_TEST := $(VENV)/.test-installed
PIP := $(BIN)/pip install -q -c constraints.txt

.PHONY: test evaluate bench docs lint clean clean-cache

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)

$(STAMP_CORE): $(BIN)/python pyproject.toml constraints.txt
	$(PIP) -e ".[rl]"
	touch $@

# one pip run for everything the tests need (not the core's and then the test extra's: on a
# fresh clone a second resolution and install pass is time spent twice); it installs the core
# too. Without bytecode: pip compiling every file of torch and the rest was 37 of its 87 s, and
# the suite imports a fraction of them; Python writes those as it imports them (the test run
# allows it even where PYTHONDONTWRITEBYTECODE is set, or every process would compile them).
$(STAMP_TEST): $(BIN)/python pyproject.toml constraints.txt
	$(PIP) --no-compile -e ".[rl,test]"
	touch $(STAMP_CORE) $@

test: $(STAMP_TEST)
	$(BIN)/ruff check .
	env -u PYTHONDONTWRITEBYTECODE $(BIN)/python -m pytest -n 2

evaluate: $(STAMP_CORE)
	$(BIN)/python -m phantom_mmac.evaluate

STAMP_BENCH := $(VENV)/.bench-installed

$(STAMP_BENCH): $(STAMP_TEST)
	$(PIP) -e ".[rl,test,bench]"
	touch $@

bench: $(STAMP_BENCH)
	$(BIN)/python benchmarks/bench_env.py
	$(BIN)/python benchmarks/bench_cluster.py
	$(BIN)/python benchmarks/bench_sweep.py
	$(BIN)/python benchmarks/bench_policies.py
	$(BIN)/python benchmarks/bench_evaluate.py
	$(BIN)/python benchmarks/bench_evaluate.py --command
	$(BIN)/python benchmarks/bench_cold_start.py --evaluate
	$(BIN)/python benchmarks/bench_train.py
	$(BIN)/python benchmarks/bench_fresh_clone.py

STAMP_DOCS := $(VENV)/.docs-installed

$(STAMP_DOCS): $(STAMP_CORE)
	$(PIP) -e ".[rl,docs]"
	touch $@

# The site of mkdocs.yml on http://127.0.0.1:8000, rebuilt on every edit of docs/ or a docstring.
docs: $(STAMP_DOCS)
	$(BIN)/python -m mkdocs serve

lint: $(STAMP_TEST)
	$(BIN)/ruff check .

clean: clean-cache
	rm -rf $(VENV) build site *.egg-info

# numba's disk cache: needed after editing a compiled helper or constant used by a kernel in
# another file (the cache is invalidated only by a change of the kernel's own file).
clean-cache:
	find phantom_mmac -name '*.nbi' -delete -o -name '*.nbc' -delete
