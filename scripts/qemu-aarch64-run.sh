#!/bin/sh
# Runs one aarch64 Linux program on an x86-64 machine under qemu-user:
#   scripts/qemu-aarch64-run.sh PROGRAM [ARGS...]
# Used as CMAKE_CROSSCOMPILING_EMULATOR (cmake/toolchains/aarch64-linux-gnu.cmake) and by the
# aarch64 wheel test. QEMU_LD_PREFIX picks the target's libraries (default: Debian's cross
# libraries in /usr/aarch64-linux-gnu; the wheel test points it at its arm64 root).
#
# Why the mount namespace: ONNX Runtime's cpuinfo reads the host's /sys/devices/system/cpu/*/cache
# topology while the library loads, and under qemu-user 7.2 that crashes inside dlopen. An empty
# tmpfs over /sys/devices/system/cpu, in a private mount namespace that ends with this program,
# hides that topology (ORT then warns that it cannot detect CPU features and runs its generic
# kernels). The host's /sys is untouched.
set -eu
if [ $# -lt 1 ]; then
  echo "usage: $0 PROGRAM [ARGS...]  (runs an aarch64 program under qemu-user)" >&2
  exit 2
fi
QEMU=${QEMU_AARCH64:-qemu-aarch64}
if ! command -v "$QEMU" >/dev/null 2>&1; then
  echo "$0: $QEMU not found; install it with: sudo apt-get install qemu-user" >&2
  exit 127
fi
export QEMU_LD_PREFIX="${QEMU_LD_PREFIX:-/usr/aarch64-linux-gnu}"
if [ "${GAITCAST_QEMU_IN_NS:-}" = 1 ]; then
  # Inside the namespace: hide the CPU topology, then become the program (its exit status is ours).
  mount -t tmpfs -o size=64k,mode=0555 gaitcast-nocpu /sys/devices/system/cpu
  unset GAITCAST_QEMU_IN_NS
  exec "$QEMU" "$@"
fi
# Root makes a plain mount namespace; anyone else a user namespace that maps them to root in it.
if [ "$(id -u)" = 0 ]; then ns="-m"; else ns="-r -m"; fi
# shellcheck disable=SC2086
GAITCAST_QEMU_IN_NS=1 exec unshare $ns --propagation private sh "$0" "$@"
