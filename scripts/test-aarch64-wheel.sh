#!/usr/bin/env bash
# The Python package on aarch64, end to end on an x86-64 machine (`make test-aarch64-wheel`):
#   1. an arm64 Debian 12 root (scripts/make-arm64-root.sh; cached, reused);
#   2. the wheel cross-built by scikit-build-core with cmake/toolchains/aarch64-linux-gnu.cmake,
#      against the root's Python 3.11 headers, tagged cp311-cp311-linux_aarch64;
#   3. its dependencies as aarch64 wheels from PyPI (the versions this machine's .venv runs);
#   4. under qemu-user, the root's own pip installs the wheel and the dependencies, and
#      gaitcast.Runtime runs both checked-in bundles: predictions must equal x86-64's within the
#      parity tests' tolerance (tests/aarch64/wheel_parity.py).
# Emulated, so slow and no measure of speed: docs/deploy.md gives its duration.
set -euo pipefail
cd "$(dirname "$0")/.."
VPY=${VPY:-.venv/bin/python}
OUT=${OUT:-build/aarch64-wheel}
t0=$(date +%s)
step() { echo "gaitcast aarch64 wheel [$(( $(date +%s) - t0 )) s]: $*"; }

ROOT=$(bash scripts/make-arm64-root.sh)
step "arm64 root $ROOT"
rm -rf "$OUT/dist" "$OUT/site"
mkdir -p "$OUT/dist" "$OUT/wheels"

# 2. Cross-build. scikit-build-core takes the platform tag from _PYTHON_HOST_PLATFORM and the
# extension suffix from SETUPTOOLS_EXT_SUFFIX; pybind11 would ask the build machine's interpreter for
# the suffix (x86_64), so PYTHON_MODULE_EXTENSION names the target's.
# Debian's pyconfig.h picks <aarch64-linux-gnu/python3.11/pyconfig.h>: -idirafter finds it in the
# root after the cross toolchain's own headers, so the target's C library headers stay the toolchain's.
step "cross-building the wheel"
_PYTHON_HOST_PLATFORM=linux-aarch64 SETUPTOOLS_EXT_SUFFIX=.cpython-311-aarch64-linux-gnu.so \
  "$VPY" -m pip wheel -q --no-build-isolation --no-deps -w "$OUT/dist" . \
    -Cbuild-dir=build/py-aarch64 \
    -Ccmake.define.CMAKE_TOOLCHAIN_FILE="$PWD/cmake/toolchains/aarch64-linux-gnu.cmake" \
    -Ccmake.define.Python3_INCLUDE_DIR="$ROOT/usr/include/python3.11" \
    -Ccmake.define.PYTHON_MODULE_EXTENSION=.cpython-311-aarch64-linux-gnu.so \
    -Ccmake.define.CMAKE_CXX_FLAGS="-idirafter $ROOT/usr/include" 2>&1 | { grep -v "^WARNING: Location" || true; }
whl=$(ls "$OUT"/dist/gaitcast-*-cp311-cp311-linux_aarch64.whl 2>/dev/null || true)
[ -n "$whl" ] || { echo "gaitcast: no cp311-cp311-linux_aarch64 wheel in $OUT/dist" >&2; ls "$OUT/dist" >&2; exit 1; }
for so in $("$VPY" -m zipfile -l "$whl" | awk '/\.so /{print $1}'); do
  "$VPY" -m zipfile -e "$whl" "$OUT/inspect" >/dev/null
  file "$OUT/inspect/$so" | grep -q "ARM aarch64" || { echo "gaitcast: $so in $whl is not aarch64" >&2; exit 1; }
done
n_so=$("$VPY" -m zipfile -l "$whl" | grep -c '\.cpython-311-aarch64-linux-gnu\.so ' || true)
[ "$n_so" -ge 2 ] || { echo "gaitcast: $whl lacks the two aarch64 extension modules (_core, _firmware)" >&2; exit 1; }
step "built $(basename "$whl")"

# 3. The dependencies for the target, resolved by pip for that platform, pinned to this machine's
# versions of the numerical ones so the comparison is like for like.
pins=$("$VPY" -c "import numpy, scipy, onnxruntime; print(f'numpy=={numpy.__version__} scipy=={scipy.__version__} onnxruntime=={onnxruntime.__version__}')")
step "downloading aarch64 wheels ($pins and the package's other dependencies)"
# shellcheck disable=SC2086
"$VPY" -m pip download -q --only-binary=:all: --platform manylinux_2_28_aarch64 --platform manylinux2014_aarch64 \
  --platform linux_aarch64 --python-version 3.11 --implementation cp --abi cp311 --abi abi3 --abi none \
  -d "$OUT/wheels" "$whl" $pins 2>&1 | { grep -v "^WARNING: Location" || true; }

# 4. Install with the target's pip, under emulation, into a fresh folder (the cached root stays clean).
run_arm() { QEMU_LD_PREFIX="$ROOT" bash scripts/qemu-aarch64-run.sh "$ROOT/usr/bin/python3.11" "$@"; }
step "installing under qemu-user with the arm64 root's pip"
run_arm -m pip install -q --no-index --find-links "$OUT/wheels" --no-compile --target "$OUT/site" \
  --disable-pip-version-check "$whl" 2>&1 | { grep -v "^WARNING: Location" || true; }
[ -d "$OUT/site/gaitcast" ] || { echo "gaitcast: the emulated pip did not install gaitcast" >&2; exit 1; }

step "x86-64 reference predictions"
ORT_DISABLE_TELEMETRY=1 "$VPY" tests/aarch64/wheel_parity.py write "$OUT/x86_64.npz"
step "aarch64 predictions under qemu-user"
ORT_DISABLE_TELEMETRY=1 PYTHONPATH="$OUT/site" PYTHONNOUSERSITE=1 \
  run_arm tests/aarch64/wheel_parity.py check "$OUT/x86_64.npz"
step "done"
