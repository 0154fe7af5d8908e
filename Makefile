# Two commands on a fresh clone: `make demo` and `make test`. Both set up .venv themselves.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
OUT ?= out

.PHONY: test test-fast demo bench diagrams docs notebooks clean

$(PY):
	$(PYTHON) -m venv $(VENV)

$(STAMP): pyproject.toml | $(PY)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

# One pytest worker per core; each test module stays on one worker, so its fixtures run once.
test: $(STAMP)
	$(PY) -m pytest -q -n auto --dist loadfile

# The quick loop to run after every change: everything but the tests marked slow (including the
# browser tests), one worker per core as in `make test`.
test-fast: $(STAMP)
	$(PY) -m pytest -q -m "not slow" -n auto --dist loadfile

demo: $(STAMP)
	$(VENV)/bin/drake-hoop demo --out $(OUT)

bench: $(STAMP)
	$(PY) -m pip install --quiet -e '.[dev,bench]'
	$(PY) benchmarks/run_all.py

# Every notebook executed into $(OUT)/notebooks/NAME.html; what they save goes to the same folder
# (DRAKE_HOOP_OUT). `make notebooks QUICK=1` runs their short settings.
notebooks: $(STAMP)
	mkdir -p $(OUT)/notebooks
	DRAKE_HOOP_OUT="$(abspath $(OUT))" DRAKE_HOOP_QUICK="$(QUICK)" MPLBACKEND=Agg \
	  $(VENV)/bin/jupyter nbconvert --to html --execute --ExecutePreprocessor.timeout=1800 \
	  --output-dir $(OUT)/notebooks notebooks/*.ipynb

diagrams: $(STAMP)
	$(PY) -m drake_hoop.app.pictures diagrams

# The command-line reference, generated from the parsers (tests/test_docs.py checks it is current).
docs: $(STAMP)
	$(PY) -m drake_hoop.app.clidoc --out docs/cli.md

clean:
	rm -rf $(VENV) $(OUT) .pytest_cache
