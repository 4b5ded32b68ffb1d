#!/usr/bin/env bash
# Build an arm64 Debian Python 3.11 sysroot for qemu-user-static (no root needed to *use* it).
#
#   scripts/aarch64_sysroot.sh [DIR]          default DIR: .cache/aarch64-sysroot
#
# Needs: apt with the arm64 architecture enabled (`dpkg --add-architecture arm64 && apt-get
# update`, done here when run as root) and qemu-user-static. The packages are fetched with
# `apt-get download` and unpacked with `dpkg -x`: nothing is installed on the host.
# Trap: onnxruntime segfaults on import under qemu unless
# the sysroot has an ARM-style proc/cpuinfo (qemu's -L serves it in place of the host's).
set -euo pipefail
DIR=${1:-.cache/aarch64-sysroot}
DEBS="$DIR.debs"
if [ -x "$DIR/usr/bin/python3.11" ] && [ -f "$DIR/proc/cpuinfo" ]; then
    echo "sysroot ready: $DIR"; exit 0
fi
if ! dpkg --print-foreign-architectures | grep -qx arm64; then
    [ "$(id -u)" = 0 ] || { echo "error: arm64 apt architecture missing; as root: dpkg --add-architecture arm64 && apt-get update" >&2; exit 2; }
    dpkg --add-architecture arm64 && apt-get update -qq
fi
mkdir -p "$DEBS" "$DIR"
# the recursive run-time dependencies of python3.11 (+ libstdc++ for onnxruntime), arm64 only
pkgs=$(apt-cache depends --recurse --no-recommends --no-suggests --no-conflicts --no-breaks \
        --no-replaces --no-enhances python3.11:arm64 libstdc++6:arm64 libgcc-s1:arm64 \
       | grep -E '^[a-z0-9]' | grep ':arm64$' | sort -u)
(cd "$DEBS" && apt-get download $pkgs >/dev/null)
for deb in "$DEBS"/*.deb; do dpkg -x "$deb" "$DIR"; done
mkdir -p "$DIR/proc"
cat > "$DIR/proc/cpuinfo" <<'CPU'
processor	: 0
BogoMIPS	: 50.00
Features	: fp asimd evtstrm aes pmull sha1 sha2 crc32 atomics fphp asimdhp cpuid asimdrdm lrcpc dcpop asimddp
CPU implementer	: 0x41
CPU architecture: 8
CPU variant	: 0x3
CPU part	: 0xd0c
CPU revision	: 1

CPU
echo "sysroot ready: $DIR ($(ls "$DEBS" | wc -l) packages)"
