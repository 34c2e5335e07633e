#!/usr/bin/env bash
# The aarch64 ONNX Runtime library for the cross-built tests: the same PyPI wheel a board's pip
# installs (manylinux_2_28_aarch64), unpacked into DEST (default .deps/onnxruntime-aarch64).
# Prints the library's path. ORT_VERSION picks the release (default 1.32.0).
set -euo pipefail
cd "$(dirname "$0")/.."
DEST=${1:-.deps/onnxruntime-aarch64}
VER=${ORT_VERSION:-1.32.0}
PY=${PY:-python3}
lib="$DEST/libonnxruntime.so.$VER"
if [ ! -f "$lib" ]; then
  work=$(mktemp -d)
  trap 'rm -rf "$work"' EXIT
  echo "gaitcast: fetching onnxruntime $VER for aarch64 (PyPI wheel) into $DEST" >&2
  "$PY" -m pip download -q --no-deps --only-binary=:all: --platform manylinux_2_28_aarch64 \
        --python-version 3.11 --implementation cp -d "$work" "onnxruntime==$VER" >&2
  whl=$(ls "$work"/onnxruntime-*.whl)
  "$PY" -m zipfile -e "$whl" "$work/x" >/dev/null
  mkdir -p "$DEST"
  cp "$work/x/onnxruntime/capi/libonnxruntime.so.$VER" "$lib.tmp" && mv "$lib.tmp" "$lib"
fi
echo "$(cd "$DEST" && pwd)/libonnxruntime.so.$VER"
