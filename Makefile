# Two commands on a fresh clone: `make demo` and `make test`. Both set up .venv themselves.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
OUT ?= out

.PHONY: test test-fast demo bench diagrams docs clean

$(PY):
	$(PYTHON) -m venv $(VENV)

$(STAMP): pyproject.toml | $(PY)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

# One pytest worker per core; each test module stays on one worker, so its fixtures run once.
test: $(STAMP)
	$(PY) -m pytest -q -n auto --dist loadfile

# The quick loop to run after every change: everything but the tests marked slow.
test-fast: $(STAMP)
	$(PY) -m pytest -q -m "not slow"

demo: $(STAMP)
	$(VENV)/bin/drake-hoop demo --out $(OUT)

bench: $(STAMP)
	$(PY) -m pip install --quiet -e '.[dev,bench]'
	$(PY) benchmarks/run_all.py

diagrams: $(STAMP)
	$(PY) -m drake_hoop.app.pictures diagrams

# The command-line reference, generated from the parsers (tests/test_docs.py checks it is current).
docs: $(STAMP)
	$(PY) -m drake_hoop.app.clidoc --out docs/cli.md

clean:
	rm -rf $(VENV) $(OUT) .pytest_cache
