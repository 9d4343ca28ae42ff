# The README's two commands. Both create .venv on first use and install momaviz into it.
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.momaviz-installed

.PHONY: demo test lint clean

# The other tools' readers the differential tests compare against (Ultralytics, labelme) go into
# $(VENV)/reference without their dependencies, outside momaviz's environment (tests/reference_readers.py).
$(STAMP): pyproject.toml tests/reference/requirements.txt
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -e '.[test]'
	$(BIN)/python -m pip install --quiet --disable-pip-version-check --no-deps --upgrade \
		--target $(VENV)/reference -r tests/reference/requirements.txt
	@touch $(STAMP)

demo: $(STAMP)
	$(BIN)/momaviz demo

test: $(STAMP)
	$(BIN)/python -m pytest --durations=10

lint: $(STAMP)
	$(BIN)/ruff check momaviz tests scripts
	$(BIN)/ruff format --check momaviz tests scripts
	$(BIN)/mypy momaviz/pipelines momaviz/cli --ignore-missing-imports --follow-imports=silent --warn-unused-ignores

clean:
	rm -rf $(VENV) demo-out results recordings/*.rrd tables.md
