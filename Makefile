# Two set-up commands: `make demo` and `make test`. Both create .venv when missing.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
DEMO_DIR ?= frfdecouple-demo
# extra options for benchmarks/run.py, e.g. BENCH_ARGS="--peer-path DIR"
BENCH_ARGS ?=

.PHONY: demo test test-fast lint bench docs fuzz clean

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

$(VENV)/.installed-docs: pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e ".[docs]"
	touch $@

demo: $(VENV)/.installed-base
	$(VENV)/bin/frfdecouple demo -o $(DEMO_DIR)

test: $(VENV)/.installed-test
	$(PY) -m pytest -q

# everything but the tests marked slow (see CONTRIBUTING.md): about three minutes on 2 cores
test-fast: $(VENV)/.installed-test
	$(PY) -m pytest -q -m "not slow"

lint: $(VENV)/.installed-test
	$(PY) -m ruff check src tests benchmarks examples
	$(PY) -m mypy
	$(VENV)/bin/lint-imports

# a long fuzzing campaign of every input format (tests/fuzz/fuzz_harness.py; counts in docs/errors.md)
FUZZ_PER_FORMAT ?= 10000
fuzz: $(VENV)/.installed-test
	-$(PY) -m pip install --quiet "atheris>=2.3"
	$(PY) tests/fuzz/fuzz_harness.py --atheris --per-format $(FUZZ_PER_FORMAT) \
		--json tests/data/fuzz/campaign.json

bench: $(VENV)/.installed-bench
	$(PY) benchmarks/run.py --output BENCHMARKS.md $(BENCH_ARGS)

# the API reference site, warnings as errors, offline; lands in docs/_build/html
docs: $(VENV)/.installed-docs
	rm -rf docs/_build docs/api docs/gallery
	$(PY) -m sphinx -b html -W --keep-going -q docs docs/_build/html

clean:
	rm -rf $(VENV) $(DEMO_DIR) build *.egg-info docs/_build docs/api docs/gallery
