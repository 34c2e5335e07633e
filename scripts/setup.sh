#!/usr/bin/env bash
# One-time (and fast re-run) set-up of everything gaitcast's build and tests need:
# system packages, ONNX Runtime headers, and a virtual environment in .venv.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-python3}
VENV=${VENV:-.venv}

# --- system packages (Debian 12/13)
need=()
command -v g++ >/dev/null || need+=(g++)
command -v ninja >/dev/null || need+=(ninja-build)
command -v cmake >/dev/null || need+=(cmake)
command -v socat >/dev/null || need+=(socat)
[ -f /usr/include/eigen3/Eigen/Core ] || need+=(libeigen3-dev)
[ -f /usr/include/gtest/gtest.h ] || need+=(libgtest-dev)
[ -f /usr/include/nlohmann/json.hpp ] || need+=(nlohmann-json3-dev)  # gaitcast_sim C tests read tests/vectors/*.json
$PY -c "import venv, ensurepip" 2>/dev/null || need+=(python3-venv)
# the live view's browser tests (tests/view): headless Chromium driven by Selenium
command -v chromium >/dev/null || need+=(chromium)
command -v chromedriver >/dev/null || need+=(chromium-driver)
# Embedded boards (docs/deploy.md): aarch64 cross toolchain + qemu-user, GoogleTest sources for the
# target, the Cortex-M4F toolchain + newlib-nano + QEMU's MPS2 boards, debootstrap for the arm64
# root of the wheel test. Each is checked first, so a set-up machine runs no apt at all.
cross=()
command -v aarch64-linux-gnu-g++ >/dev/null || cross+=(crossbuild-essential-arm64)
command -v qemu-aarch64 >/dev/null || cross+=(qemu-user)
[ -f /usr/src/googletest/CMakeLists.txt ] || cross+=(googletest)
command -v arm-none-eabi-gcc >/dev/null || cross+=(gcc-arm-none-eabi)
[ -f /usr/lib/arm-none-eabi/newlib/libc_nano.a ] || cross+=(libnewlib-arm-none-eabi)
command -v qemu-system-arm >/dev/null || cross+=(qemu-system-arm)
command -v debootstrap >/dev/null || cross+=(debootstrap)
if [ ${#need[@]} -gt 0 ] || [ ${#cross[@]} -gt 0 ]; then
  if [ "$(id -u)" = 0 ]; then
    echo "gaitcast setup: installing ${need[*]} ${cross[*]}"
    DEBIAN_FRONTEND=noninteractive apt-get update -qq
    if [ ${#need[@]} -gt 0 ]; then
      DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${need[@]}" >/dev/null
    fi
    # No recommends: qemu-system-arm would bring a GUI stack the tests never use.
    if [ ${#cross[@]} -gt 0 ]; then
      DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${cross[@]}" >/dev/null
    fi
  else
    echo "gaitcast setup: missing system packages. Run:" >&2
    echo "  sudo apt-get update && sudo apt-get install -y ${need[*]} ${cross[*]}" >&2
    exit 1
  fi
fi

# --- ONNX Runtime headers (the library itself comes from the onnxruntime wheel at run time)
bash scripts/fetch-ort-headers.sh .deps/onnxruntime

# --- virtual environment
if [ ! -x "$VENV/bin/python" ]; then
  echo "gaitcast setup: creating $VENV"
  $PY -m venv "$VENV"
fi
stamp="$VENV/.gaitcast-requirements-$(sha256sum requirements-dev.txt | cut -c1-16)"
if [ ! -f "$stamp" ]; then
  echo "gaitcast setup: installing Python requirements into $VENV"
  "$VENV/bin/python" -m pip install -q --upgrade pip 2>&1 | grep -v "^WARNING: Location" || true
  # torch first and alone: the pin resolves to the local CPU build, never a CUDA download.
  "$VENV/bin/python" -m pip install -q torch==2.13.0 2>&1 | grep -v "^WARNING: Location" || true
  "$VENV/bin/python" -m pip install -q -r requirements-dev.txt 2>&1 | grep -v "^WARNING: Location" || true
  "$VENV/bin/python" -c "import torch, onnxruntime, scipy, serial, can" \
    || { echo "gaitcast setup: Python requirements failed to install" >&2; exit 1; }
  rm -f "$VENV"/.gaitcast-requirements-*
  touch "$stamp"
fi
