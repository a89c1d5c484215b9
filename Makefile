# The two commands a new user needs:
#   make demo   set up .venv (ROS 2 wheels included) and fly the nominal scenario
#   make test   set up .venv and run the test suite
PYTHON ?= python3.11
VENV   ?= .venv
BIN    := $(VENV)/bin
OUT    ?= out/demo
# DDS stays on this machine; each test session picks its own domain (test/conftest.py).
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST

.PHONY: demo test bench clean

# The editable install also builds the interfaces in msg/ (setup.py runs CMake/rosidl; the
# generated flapping_sil/msg/ lands in the source tree, git-ignored) and the tf2_msgs
# stand-in in interfaces/ (into the venv): see docs/messages.md.
INTERFACE_FILES := CMakeLists.txt package.xml $(wildcard msg/*.msg cmake/*.cmake) \
	$(wildcard interfaces/*/CMakeLists.txt interfaces/*/package.xml interfaces/*/msg/*.msg)
$(BIN)/.installed: requirements.txt constraints.txt pyproject.toml setup.py $(INTERFACE_FILES)
	@command -v $(PYTHON) >/dev/null || { echo "error: $(PYTHON) not found (ROS 2 Kilted wheels need CPython 3.11); set PYTHON=/path/to/python3.11"; exit 1; }
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade "pip>=24"
	$(BIN)/python -m pip install --quiet -r requirements.txt -c constraints.txt
	$(BIN)/python -m pip install --quiet --no-deps --no-build-isolation -e .
	@touch $@

demo: $(BIN)/.installed
	$(BIN)/flapping-sil demo --out $(OUT)

test: $(BIN)/.installed
	$(BIN)/python -m pytest -q

bench: $(BIN)/.installed
	$(BIN)/python benchmarks/bench_engine.py

clean:
	rm -rf $(VENV) out build *.egg-info
