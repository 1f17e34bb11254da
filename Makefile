# Two entry points for a fresh machine (see README):
#   make run   -> venv + the system's main job
#   make test  -> venv + the whole test suite
PY ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: run test lint venv experiment clean

$(STAMP): pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -e '.[dev]'
	touch $(STAMP)

venv: $(STAMP)

run: $(STAMP)
	$(BIN)/soccer-host up

experiment: $(STAMP)
	$(BIN)/soccer-host experiment --json out/experiment.json --plot out/experiment.png

test: $(STAMP)
	$(BIN)/python -m pytest -q

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/mypy soccer/control soccer/kernel soccer/radio/codec.py

clean:
	rm -rf $(VENV) out
