# The README's two commands. Both create .venv on first use and install momaviz into it.
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.momaviz-installed

.PHONY: demo test lint clean

$(STAMP): pyproject.toml
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -e '.[test]'
	@touch $(STAMP)

demo: $(STAMP)
	$(BIN)/momaviz demo

test: $(STAMP)
	$(BIN)/python -m pytest --durations=10

lint: $(STAMP)
	$(BIN)/ruff check momaviz tests scripts
	$(BIN)/ruff format --check momaviz tests scripts

clean:
	rm -rf $(VENV) demo-out results recordings/*.rrd tables.md
