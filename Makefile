# The README's two commands: `make demo` (set up, then a full HIL run) and `make test` (set up, then
# lint and the whole test suite). Set-up is a virtual environment with the project installed and the
# vehicle FMU built from its C sources; it is redone only when pyproject.toml changes.

PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python

.PHONY: demo test setup browser clean

demo: setup
	$(PY) -m tools.cli demo

test: setup browser
	$(PY) -m ruff check .
	$(PY) -m pytest

# Debian's Chromium for the web-viewer screenshot test; where it cannot be installed (not root, no
# apt) that one test says so and skips.
browser:
	@command -v chromium >/dev/null || { [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null && \
		(DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null 2>&1 || \
		 (apt-get update -qq >/dev/null 2>&1 && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null 2>&1)) ; } || \
		echo "chromium not installed: the web-viewer test will skip"

setup: $(VENV)/.installed

$(VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(VENV)/bin/pip install --quiet --upgrade pip
	$(VENV)/bin/pip install --quiet -e '.[test]'
	$(PY) -m emulator.cli build-fmu
	touch $@

clean:
	rm -rf $(VENV) runs build *.egg-info
