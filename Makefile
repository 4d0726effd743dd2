# Two set-up commands: `make demo` and `make test`. Both create .venv when missing.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
DEMO_DIR ?= frfdecouple-demo
# extra options for benchmarks/run.py, e.g. BENCH_ARGS="--peer-path DIR"
BENCH_ARGS ?=

.PHONY: demo test lint bench fuzz clean

$(VENV)/.installed-base: pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e ".[control,uff,hdf5]"
	touch $@

$(VENV)/.installed-test: pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e ".[test]"
	touch $(VENV)/.installed-base $@

$(VENV)/.installed-bench: pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet -e ".[all]"
	touch $@

demo: $(VENV)/.installed-base
	$(VENV)/bin/frfdecouple demo -o $(DEMO_DIR)

test: $(VENV)/.installed-test
	$(PY) -m pytest -q

lint: $(VENV)/.installed-test
	$(PY) -m ruff check src tests benchmarks examples
	$(PY) -m mypy

# a long fuzzing campaign of every input format (tests/fuzz/fuzz_harness.py; counts in docs/errors.md)
FUZZ_PER_FORMAT ?= 10000
fuzz: $(VENV)/.installed-test
	-$(PY) -m pip install --quiet "atheris>=2.3"
	$(PY) tests/fuzz/fuzz_harness.py --atheris --per-format $(FUZZ_PER_FORMAT) \
		--json tests/data/fuzz/campaign.json

bench: $(VENV)/.installed-bench
	$(PY) benchmarks/run.py --output BENCHMARKS.md $(BENCH_ARGS)

clean:
	rm -rf $(VENV) $(DEMO_DIR) build *.egg-info
