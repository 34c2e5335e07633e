#!/usr/bin/env bash
# Obtain ONNX Runtime C/C++ headers into DEST (default .deps/onnxruntime) from Debian's
# libonnxruntime-dev package. Only the headers are used: the package's CMake files are broken and
# the library itself is loaded at run time (see docs/architecture.md).
# The trixie suite is read with a throw-away sources list, lists and cache in a temporary folder, so
# the system's apt state is untouched and no root is needed (apt still checks the archive's
# signature). CMake calls this as its fallback when its own SHA-256-pinned download of the same
# package fails (cmake/GaitcastFetchOrtHeaders.cmake).
set -euo pipefail
DEST=${1:-.deps/onnxruntime}
if [ -f "$DEST/include/onnxruntime_cxx_api.h" ]; then exit 0; fi
if [ -f /usr/include/onnxruntime/onnxruntime_cxx_api.h ]; then exit 0; fi  # system package
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
mkdir -p "$work/lists/partial" "$work/cache/archives/partial"
cat > "$work/sources.list" <<SRC
deb [signed-by=/usr/share/keyrings/debian-archive-keyring.gpg] http://deb.debian.org/debian trixie main
SRC
opts=(-o Dir::Etc::SourceList="$work/sources.list" -o Dir::Etc::SourceParts=/dev/null
      -o Dir::State::Lists="$work/lists" -o Dir::Cache="$work/cache" -o Debug::NoLocking=1
      -o APT::Sandbox::User=root)
echo "gaitcast: fetching ONNX Runtime headers (Debian trixie libonnxruntime-dev) into $DEST"
apt-get "${opts[@]}" -qq update
( cd "$work" && apt-get "${opts[@]}" -qq download libonnxruntime-dev )
dpkg -x "$work"/libonnxruntime-dev_*.deb "$work/x"
hdr=$(dirname "$(find "$work/x" -name onnxruntime_cxx_api.h | head -n1)")
[ -n "$hdr" ] || { echo "gaitcast: libonnxruntime-dev has no onnxruntime_cxx_api.h" >&2; exit 1; }
mkdir -p "$DEST/include"
cp "$hdr"/*.h "$DEST/include/"
echo "gaitcast: ONNX Runtime headers in $DEST/include"
