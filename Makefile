# The README's two commands: `make demo` (set up, then a full HIL run) and `make test` (set up, then
# lint and the whole test suite). Set-up is a virtual environment with the project installed and the
# vehicle FMU built from its C sources; it is redone only when pyproject.toml changes.

PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python

.PHONY: demo test test-socketcan setup browser vm clean

demo: setup
	$(PY) -m tools.cli demo

# The SocketCAN tests go first, so that the whole suite's summary is the last line.
test: setup browser vm
	$(PY) -m ruff check .
	$(MAKE) test-socketcan
	$(PY) -m pytest -m "not socketcan"

# The tests on a real SocketCAN vcan0: this kernel's, or Debian's kernel booted under QEMU (a few
# minutes of CPU emulation); without either they say why and skip.
test-socketcan: setup vm
	$(PY) -m pytest -m socketcan hil_tests/test_socketcan.py

# Debian's Chromium for the web-viewer screenshot test; where it cannot be installed (not root, no
# apt) that one test says so and skips.
browser:
	@command -v chromium >/dev/null || { [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null && \
		(DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null 2>&1 || \
		 (apt-get update -qq >/dev/null 2>&1 && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null 2>&1)) ; } || \
		echo "chromium not installed: the web-viewer test will skip"

# QEMU and kmod from Debian (as root), and the VM's kernel, busybox and can-utils into the cache
# (~/.cache/fume-hil/vm), fetched once; where that cannot be done the SocketCAN tests say so and skip.
vm: setup
	@$(PY) -m tools.vcan_vm --prepare --install || echo "no VM for SocketCAN: the SocketCAN tests will skip"

setup: $(VENV)/.installed

$(VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(VENV)/bin/pip install --quiet --upgrade pip
	$(VENV)/bin/pip install --quiet -e '.[test]'
	$(PY) -m emulator.cli build-fmu
	touch $@

clean:
	rm -rf $(VENV) runs build *.egg-info
