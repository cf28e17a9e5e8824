#!/usr/bin/env bash
# tests/vcan/setup.sh: install what the vcan suite needs on a Debian 12 machine.
#
# What it does (as root, idempotent; a fast no-op when all is present):
#   - apt-get update, at most once, and only when something must be installed
#     or downloaded;
#   - apt-get install --no-install-recommends of the packages that are missing:
#     qemu-system-x86 (qemu-system-x86_64), busybox-static (/bin/busybox, the
#     guest's userland), can-utils (cangen, candump, ... on host and in guest);
#   - a Debian kernel with CAN modules for the guest, NOT installed as the
#     host's kernel: the package that linux-image-amd64 depends on (e.g.
#     linux-image-6.1.0-48-amd64) is fetched with `apt-get download` and
#     unpacked with `dpkg -x` into $LFD_VCAN_CACHE/kernel/<version>/; the
#     version in use is recorded in $LFD_VCAN_CACHE/kernel/current.
# It prints one line per thing it did or found.
#
# Hosts whose kernel has vcan natively need only can-utils (run.sh runs the
# suite directly there); setup.sh still prepares the VM pieces unless
# LFD_VCAN_SETUP_VM=0.
#
# Environment:
#   LFD_VCAN_CACHE     cache dir (default: tests/vcan/.cache beside this script)
#   LFD_VCAN_KERNEL_PKG  kernel package to use (default: what linux-image-amd64
#                      depends on)
#   LFD_VCAN_SETUP_VM  0 = skip qemu, busybox and the kernel (default 1)
#
# Exit codes: 0 ready, 1 something could not be installed (message says what).
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
cache="${LFD_VCAN_CACHE:-$here/.cache}"
setup_vm="${LFD_VCAN_SETUP_VM:-1}"

say() { printf 'setup.sh: %s\n' "$*"; }
die() { printf 'setup.sh: error: %s\n' "$*" >&2; exit 1; }

apt_updated=0
apt_update_once() {
    if [ "$apt_updated" = 0 ]; then
        say "apt-get update"
        DEBIAN_FRONTEND=noninteractive apt-get update -qq \
            || die "apt-get update failed"
        apt_updated=1
    fi
}

need_root() {
    [ "$(id -u)" = 0 ] || die "must run as root to $1 (or install it by hand)"
}

pkg_installed() {
    dpkg-query -W -f='${Status}' "$1" 2>/dev/null | grep 'install ok installed' >/dev/null
}

# --- Debian packages --------------------------------------------------------
want=()
command -v cangen >/dev/null && command -v candump >/dev/null \
    || want+=(can-utils)
if [ "$setup_vm" != 0 ]; then
    command -v qemu-system-x86_64 >/dev/null || want+=(qemu-system-x86)
    # The guest needs a static busybox: the dynamic one would need the host's
    # libc inside the initramfs.
    if ! pkg_installed busybox-static || [ ! -x /bin/busybox ]; then
        want+=(busybox-static)
    fi
fi
if [ "${#want[@]}" -gt 0 ]; then
    need_root "install ${want[*]}"
    apt_update_once
    say "apt-get install ${want[*]}"
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq \
        --no-install-recommends "${want[@]}" >/dev/null \
        || die "apt-get install ${want[*]} failed"
else
    say "packages present (can-utils$([ "$setup_vm" != 0 ] && echo ', qemu-system-x86, busybox-static'))"
fi

[ "$setup_vm" != 0 ] || { say "LFD_VCAN_SETUP_VM=0: skipping the guest kernel"; exit 0; }

# --- guest kernel -------------------------------------------------------------
kdir="$cache/kernel"
kernel_ok() {
    # $1 = version directory name
    local d="$kdir/$1"
    [ -f "$d/boot/vmlinuz-$1" ] \
        && [ -n "$(find "$d/lib/modules/$1/kernel/drivers/net/can" -name 'vcan.ko*' 2>/dev/null)" ]
}

if [ -f "$kdir/current" ] && kernel_ok "$(cat "$kdir/current")"; then
    say "guest kernel present: $kdir/$(cat "$kdir/current")"
    exit 0
fi

need_root "download the guest kernel package"
pkg="${LFD_VCAN_KERNEL_PKG:-}"
resolve_pkg() {
    apt-cache depends linux-image-amd64 2>/dev/null \
        | sed -n 's/^ *Depends: \(linux-image-[0-9][^ ]*\)$/\1/p' | sed -n 1p
}
if [ -z "$pkg" ]; then
    pkg="$(resolve_pkg || true)"
    if [ -z "$pkg" ]; then
        apt_update_once
        pkg="$(resolve_pkg || true)"
    fi
    [ -n "$pkg" ] || die "cannot find the package linux-image-amd64 depends on"
fi
say "guest kernel package: $pkg"

mkdir -p "$cache/debs"
# apt-get download works as root in a dir the _apt user cannot write to, with
# a notice; give it a dir it can write to so it downloads sandboxed.
chmod 777 "$cache/debs" 2>/dev/null || true
rm -f "$cache/debs/${pkg}_"*.deb
if ! (cd "$cache/debs" && apt-get download -qq "$pkg" 2>/dev/null); then
    # The lists may be stale (an old version gone from the mirror).
    [ "$apt_updated" = 1 ] && die "apt-get download $pkg failed"
    apt_update_once
    (cd "$cache/debs" && apt-get download -qq "$pkg") \
        || die "apt-get download $pkg failed"
fi
debs=("$cache/debs/${pkg}_"*.deb)
deb="${debs[0]}"
[ -f "$deb" ] || die "apt-get download $pkg left no .deb in $cache/debs"
say "downloaded $(basename "$deb") ($(du -h "$deb" | cut -f1))"

# The package name is linux-image-<version>; its files are named by <version>.
version="${pkg#linux-image-}"
tmp="$kdir/.$version.tmp.$$"
rm -rf "$tmp"
mkdir -p "$tmp"
dpkg -x "$deb" "$tmp"
[ -f "$tmp/boot/vmlinuz-$version" ] || die "$deb has no boot/vmlinuz-$version"
rm -rf "${kdir:?}/$version"
mv "$tmp" "$kdir/$version"
kernel_ok "$version" || die "$pkg has no vcan module under lib/modules/$version"
printf '%s\n' "$version" >"$kdir/current.tmp"
mv "$kdir/current.tmp" "$kdir/current"
rm -f "$deb"
say "unpacked $pkg into $kdir/$version ($(du -sh "$kdir/$version" | cut -f1))"
# Initramfs images built for another kernel are stale now.
rm -f "$cache"/initramfs-*.cpio.gz 2>/dev/null || true
