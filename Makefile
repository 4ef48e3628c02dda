# Two commands do all set-up on a fresh machine:
#   make main   - train TabularQ on ChakaPitch, evaluate against the PID, write runs/main/
#                 (models, figures, reproduction.json, TensorBoard runs; not tracked)
#   make test   - run the test suite (and build the docs with mkdocs --strict)
# make main ARGS="--out benchmarks/results" refreshes the tracked results; make docs serves
# the documentation site.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python

.PHONY: setup main test lint docs

$(VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	# The CPU build of torch first: any other torch request pulls a multi-GB CUDA build.
	$(PY) -m pip install -q torch==2.13.0
	$(PY) -m pip install -q -e ".[dev,postgres]"
	touch $@

setup: $(VENV)/.installed

main: setup
	$(PY) benchmarks/reproduction/reproduce_paper.py $(ARGS)

test: setup
	$(PY) -m pytest tests $(ARGS)

lint: setup
	$(VENV)/bin/ruff check .

docs: setup
	$(PY) -m mkdocs serve
