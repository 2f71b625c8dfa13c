VENV ?= .venv
PY := $(VENV)/bin/python
RUN_STAMP := $(VENV)/.installed-run
TEST_STAMP := $(VENV)/.installed-test

$(PY):
	python3 -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip

# `make demo` installs spikearm alone; `make test` adds the test extra (pytest, Rockpool, ruff, …)
$(RUN_STAMP): pyproject.toml | $(PY)
	$(PY) -m pip install --quiet -e .
	touch $(RUN_STAMP)

$(TEST_STAMP): pyproject.toml | $(PY)
	$(PY) -m pip install --quiet -e '.[test]'
	touch $(RUN_STAMP) $(TEST_STAMP)

.PHONY: demo test bench clean
demo: $(RUN_STAMP)
	$(VENV)/bin/spikearm demo --out demo-output

test: $(TEST_STAMP)
	$(VENV)/bin/ruff check src tests benchmarks
	$(PY) -m pytest -n auto --dist loadfile

bench: $(TEST_STAMP)
	$(PY) -m pip install --quiet -e '.[test,bench]'
	$(PY) benchmarks/run.py --quick --json benchmarks/latest.json

clean:
	rm -rf $(VENV) demo-output
