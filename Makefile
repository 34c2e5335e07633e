# gaitcast developer entry points. `make test` sets up everything missing and runs every test.
PY      ?= python3
VENV    ?= .venv
VPY     := $(VENV)/bin/python
BUILD   ?= build

.PHONY: setup dev test test-cpp test-cpp-asan test-py test-install test-aarch64 test-firmware-mcu test-aarch64-wheel bench clean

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

# The C++ core, firmware core, examples and their GoogleTest suites cross-built for aarch64 and run
# under qemu-user, with the aarch64 onnxruntime wheel's library (docs/deploy.md).
test-aarch64: setup
	cmake -S . -B $(BUILD)/aarch64 -G Ninja -DCMAKE_TOOLCHAIN_FILE=$(abspath cmake/toolchains/aarch64-linux-gnu.cmake) \
	  -DGAITCAST_WERROR=ON -DGAITCAST_ORT_LIBRARY=$$(PY=$(abspath $(VPY)) bash scripts/fetch-ort-aarch64.sh) >/dev/null
	cmake --build $(BUILD)/aarch64
	ctest --test-dir $(BUILD)/aarch64 --output-on-failure -j2

# The firmware core for a Cortex-M4F: size budget (fails the build past it) and the shared vectors on
# QEMU's mps2-an386 board (docs/protocol.md).
test-firmware-mcu: setup
	cmake -S firmware/mcu -B $(BUILD)/cortex-m4f -G Ninja -DCMAKE_TOOLCHAIN_FILE=$(abspath cmake/toolchains/cortex-m4f.cmake) \
	  -DPython3_EXECUTABLE=$(abspath $(VPY)) >/dev/null
	cmake --build $(BUILD)/cortex-m4f
	ctest --test-dir $(BUILD)/cortex-m4f --output-on-failure

# Slower, not in `make test`: the wheel cross-built for aarch64, installed and run under emulation in
# an arm64 Debian root, with x86-64 parity (docs/deploy.md says how long it takes).
test-aarch64-wheel: dev
	bash scripts/test-aarch64-wheel.sh

# pytest exits 5 when it collected nothing: that is a broken suite, reported as such.
test-py: dev
	@ORT_DISABLE_TELEMETRY=1 $(VPY) -m pytest -q tests; rc=$$?; \
	  if [ $$rc -eq 5 ]; then echo "pytest collected no tests: the suite is broken" >&2; fi; exit $$rc

# The clean-room install, wheel and run-from-the-root tests alone (part of test-py as well).
test-install: dev
	@ORT_DISABLE_TELEMETRY=1 $(VPY) -m pytest -q tests/install

test: test-cpp test-cpp-asan test-firmware-mcu test-aarch64 test-py

clean:
	rm -rf $(BUILD)
