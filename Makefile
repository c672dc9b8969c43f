# hrm_opt: everything a fresh machine needs, from python3 and make alone.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: all install test test-fast lint format demo clean

all: test

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --upgrade pip
	$(PY) -m pip install -e '.[dev]'
	touch $(STAMP)

install: $(STAMP)

test: $(STAMP)
	$(PY) -m pytest -q

# the quick loop: everything but the tests marked slow (notebooks, every method on every
# shipped problem, the wheel in a fresh virtual environment)
test-fast: $(STAMP)
	$(PY) -m pytest -q -m "not slow"

lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

format: $(STAMP)
	$(VENV)/bin/ruff check --fix .
	$(VENV)/bin/ruff format .

demo: $(STAMP)
	$(VENV)/bin/hrm-opt model info models/urdf/hrm16.urdf
	$(PY) -m hrm_opt.apps.demo --out out

clean:
	rm -rf $(VENV) out .pytest_cache build *.egg-info
