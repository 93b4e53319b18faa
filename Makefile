# The README's two commands: `make demo` (set up, then a full HIL run) and `make test` (set up, then
# lint and the whole test suite). Set-up is a virtual environment with the project installed and the
# vehicle FMU built from its C sources; it is redone only when pyproject.toml changes.

PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python

.PHONY: demo test setup clean

demo: setup
	$(PY) -m tools.cli demo

test: setup
	$(PY) -m ruff check .
	$(PY) -m pytest

setup: $(VENV)/.installed

$(VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(VENV)/bin/pip install --quiet --upgrade pip
	$(VENV)/bin/pip install --quiet -e '.[test]'
	$(PY) -m emulator.cli build-fmu
	touch $@

clean:
	rm -rf $(VENV) runs build *.egg-info
