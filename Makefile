# gaitcast developer entry points. `make test` sets up everything missing and runs every test.
PY      ?= python3
VENV    ?= .venv
VPY     := $(VENV)/bin/python
BUILD   ?= build

.PHONY: setup dev test test-cpp test-cpp-asan test-py test-install bench clean

setup:
	bash scripts/setup.sh

# Build and install the package into the venv (incremental: CMake reuses build/py-*).
dev: setup
	$(VPY) -m pip install --no-build-isolation --no-deps -q -e . 2>&1 | grep -v "^WARNING: Location" || true
	$(VPY) -c "import gaitcast._core"

test-cpp: setup
	cmake -S . -B $(BUILD)/cpp -G Ninja -DGAITCAST_WERROR=ON -DPython3_EXECUTABLE=$(abspath $(VPY)) >/dev/null
	cmake --build $(BUILD)/cpp
	ctest --test-dir $(BUILD)/cpp --output-on-failure

test-cpp-asan: setup
	cmake -S . -B $(BUILD)/asan -G Ninja -DCMAKE_BUILD_TYPE=Debug -DGAITCAST_WERROR=ON -DGAITCAST_SANITIZE=ON -DPython3_EXECUTABLE=$(abspath $(VPY)) >/dev/null
	cmake --build $(BUILD)/asan
	ASAN_OPTIONS=detect_leaks=1 UBSAN_OPTIONS=print_stacktrace=1 ctest --test-dir $(BUILD)/asan --output-on-failure

# pytest exits 5 when it collected nothing: that is a broken suite, reported as such.
test-py: dev
	@ORT_DISABLE_TELEMETRY=1 $(VPY) -m pytest -q tests; rc=$$?; \
	  if [ $$rc -eq 5 ]; then echo "pytest collected no tests: the suite is broken" >&2; fi; exit $$rc

# The clean-room install, wheel and run-from-the-root tests alone (part of test-py as well).
test-install: dev
	@ORT_DISABLE_TELEMETRY=1 $(VPY) -m pytest -q tests/install

test: test-cpp test-cpp-asan test-py

clean:
	rm -rf $(BUILD)
