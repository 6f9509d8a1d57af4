#!/usr/bin/env bash
# scripts/ci-system-deps.sh: install the Debian packages the project's CI needs.
#
#   scripts/ci-system-deps.sh            # everything CI uses
#   scripts/ci-system-deps.sh vm         # only what scripts/vcan-vm needs
#   scripts/ci-system-deps.sh --check    # report what is missing, install nothing (exit 1 if any)
#
# Idempotent and quiet: when every package is already installed it only asks dpkg (well
# under a second) and runs no apt-get at all. Otherwise it runs, as root and
# non-interactively, `apt-get update` once and `apt-get install -y --no-install-recommends`
# for the missing packages only.
#
# Environment:
#   SEAT_CI_KERNEL_PACKAGE  kernel image package for the VM (default linux-image-amd64)
#   SEAT_CI_EXTRA_PACKAGES  more packages to install, space separated
set -euo pipefail

prog=ci-system-deps

usage() {
    sed -n '2,/^set -euo/{/^set -euo/d;s/^# \{0,1\}//;p}' "$0"
}

check_only=0
groups=()
for arg in "$@"; do
    case $arg in
        --check) check_only=1 ;;
        -h | --help) usage; exit 0 ;;
        all | vm | tools) groups+=("$arg") ;;
        *) printf '%s: unknown argument: %s (try --help)\n' "$prog" "$arg" >&2; exit 2 ;;
    esac
done
[[ ${#groups[@]} -gt 0 ]] || groups=(all)

kernel_pkg=${SEAT_CI_KERNEL_PACKAGE:-linux-image-amd64}

# What scripts/vcan-vm needs: the emulator, a kernel that ships vcan/can/can-raw as modules,
# a static busybox for the initramfs, cpio to pack it, and decompressors for kernels whose
# modules are .ko.xz / .ko.zst (Debian trixie and later).
vm_pkgs=(qemu-system-x86 "$kernel_pkg" busybox-static cpio xz-utils zstd)
# What the tests and benches use on the host (and, through the VM's chroot, inside it);
# systemd (systemd-analyze, systemd-sysusers) and strace for the units' tests
# (tests/test_systemd.py, test_deploy.py, test_unit_sandbox.py), even where PID 1 is not systemd;
# gcc and libc6-dev for the compiled core's build (tests/test_compiled_core.py; mypyc emits C).
tool_pkgs=(can-utils rt-tests iproute2 systemd strace gcc libc6-dev)

want=()
for g in "${groups[@]}"; do
    case $g in
        vm) want+=("${vm_pkgs[@]}") ;;
        tools) want+=("${tool_pkgs[@]}") ;;
        all) want+=("${vm_pkgs[@]}" "${tool_pkgs[@]}") ;;
    esac
done
# shellcheck disable=SC2206  # word splitting of the extra list is intended
[[ -z ${SEAT_CI_EXTRA_PACKAGES:-} ]] || want+=(${SEAT_CI_EXTRA_PACKAGES})

if ! command -v dpkg-query >/dev/null 2>&1; then
    printf '%s: dpkg-query not found: this script supports Debian/Ubuntu (apt) only.\n' "$prog" >&2
    printf '%s: needed packages: %s\n' "$prog" "${want[*]}" >&2
    exit 1
fi

missing=()
declare -A seen=()
for p in "${want[@]}"; do
    [[ -z ${seen[$p]:-} ]] || continue
    seen[$p]=1
    status=$(dpkg-query -W -f='${Status}' "$p" 2>/dev/null || true)
    [[ $status == "install ok installed" ]] || missing+=("$p")
done

if [[ ${#missing[@]} -eq 0 ]]; then
    exit 0
fi

if [[ $check_only -eq 1 ]]; then
    printf '%s: missing: %s\n' "$prog" "${missing[*]}" >&2
    exit 1
fi

if [[ $(id -u) -ne 0 ]]; then
    printf '%s: missing packages: %s\n' "$prog" "${missing[*]}" >&2
    printf '%s: run as root to install them (e.g. sudo %s %s)\n' "$prog" "$0" "${groups[*]}" >&2
    exit 1
fi

printf '%s: installing: %s\n' "$prog" "${missing[*]}" >&2
export DEBIAN_FRONTEND=noninteractive
apt_opts=(-q -y -o Dpkg::Use-Pty=0 -o APT::Color=0
    -o Dpkg::Options::=--force-confdef -o Dpkg::Options::=--force-confold)
log=$(mktemp "${TMPDIR:-/tmp}/ci-system-deps.XXXXXX")
trap 'rm -f "$log"' EXIT
if ! apt-get -q -o Dpkg::Use-Pty=0 update >"$log" 2>&1; then
    cat "$log" >&2
    printf '%s: apt-get update failed\n' "$prog" >&2
    exit 1
fi
if ! apt-get "${apt_opts[@]}" install --no-install-recommends "${missing[@]}" >"$log" 2>&1; then
    cat "$log" >&2
    printf '%s: apt-get install failed for: %s\n' "$prog" "${missing[*]}" >&2
    exit 1
fi
printf '%s: installed: %s\n' "$prog" "${missing[*]}" >&2
