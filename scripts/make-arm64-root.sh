#!/usr/bin/env bash
# An arm64 Debian 12 root for the aarch64 wheel test, from Debian's own packages: Python 3.11, pip,
# and the target's Python headers (libpython3.11-dev, which the wheel's cross build compiles against).
#   scripts/make-arm64-root.sh [DIR]     prints DIR; default $GAITCAST_CACHE/arm64-bookworm-root
#
# How: `debootstrap --foreign` downloads and unpacks the packages on this machine; its second stage
# (dpkg and the maintainer scripts, run inside the root) needs the kernel to execute arm64 programs
# (binfmt_misc with qemu-user-static), which a container or CI machine may not allow and which
# would change the whole machine. So every downloaded package is unpacked with dpkg-deb, no script
# runs, and programs in the root run as `qemu-aarch64 -L ROOT ROOT/usr/bin/python3`
# (scripts/qemu-aarch64-run.sh). Python needs none of the skipped configuration to run.
# Kept outside the repository (default /var/cache/gaitcast, else build/cache) and reused; made in
# a temporary folder and renamed, so an interrupted run leaves nothing half made.
set -euo pipefail
cd "$(dirname "$0")/.."
if [ -z "${GAITCAST_CACHE:-}" ]; then
  if mkdir -p /var/cache/gaitcast 2>/dev/null && [ -w /var/cache/gaitcast ]; then
    GAITCAST_CACHE=/var/cache/gaitcast
  else
    GAITCAST_CACHE=$PWD/build/cache
  fi
fi
ROOT=${1:-$GAITCAST_CACHE/arm64-bookworm-root}
MIRROR=${DEBIAN_MIRROR:-http://deb.debian.org/debian}
PACKAGES=python3,python3-pip,libpython3.11-dev
if [ -x "$ROOT/usr/bin/python3.11" ] && [ -f "$ROOT/usr/include/aarch64-linux-gnu/python3.11/pyconfig.h" ]; then
  echo "$ROOT"
  exit 0
fi
command -v debootstrap >/dev/null || {
  echo "gaitcast: debootstrap not found; install it with: sudo apt-get install debootstrap" >&2
  exit 1
}
mkdir -p "$(dirname "$ROOT")"
tmp=$(mktemp -d "$(dirname "$ROOT")/.arm64-root.XXXXXX")
trap 'rm -rf "$tmp"' EXIT
echo "gaitcast: making an arm64 Debian 12 root in $ROOT (debootstrap first stage, then dpkg-deb -x)" >&2
debootstrap --foreign --arch=arm64 --variant=minbase --include="$PACKAGES" bookworm "$tmp" "$MIRROR" >&2
n=0
for deb in "$tmp"/var/cache/apt/archives/*.deb; do
  dpkg-deb -x "$deb" "$tmp"
  n=$((n + 1))
done
rm -f "$tmp"/var/cache/apt/archives/*.deb
# Debian's python3 is a symlink made by the python3 package itself; check what the test needs.
for f in usr/bin/python3.11 usr/include/aarch64-linux-gnu/python3.11/pyconfig.h usr/include/python3.11/Python.h \
         usr/lib/python3/dist-packages/pip/__init__.py; do
  [ -e "$tmp/$f" ] || { echo "gaitcast: the arm64 root lacks $f after unpacking $n packages" >&2; exit 1; }
done
mv "$tmp" "$ROOT"
trap - EXIT
echo "gaitcast: arm64 root ready ($n packages) in $ROOT" >&2
echo "$ROOT"
