#!/bin/sh
# Install the Debian packages the target tests (tests/test_target.py) need:
# the Arm bare-metal cross toolchain with newlib, QEMU for Arm, and clang.
# Idempotent: packages already installed are left alone, and when nothing
# is missing the script prints nothing and exits 0. Runs apt-get update at
# most once. Needs root (or sudo).
#
#   sh scripts/install-ci-deps.sh            install what is missing
#   sh scripts/install-ci-deps.sh --smoke    say what is missing, install nothing (the tests run this)
set -eu

PACKAGES="gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm clang"

missing_packages() {
    missing=""
    for pkg in $PACKAGES; do
        status=$(dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null || true)
        case "$status" in
            *"install ok installed"*) ;;
            *) missing="$missing $pkg" ;;
        esac
    done
    echo "$missing"
}

main() {
    case "${1:-}" in
        "") smoke=0 ;;
        --smoke) smoke=1 ;;
        *) echo "install-ci-deps: unknown option $1 (only --smoke)" >&2; exit 2 ;;
    esac
    missing=$(missing_packages)
    if [ "$smoke" -eq 1 ]; then
        echo "install-ci-deps: of $PACKAGES, missing:${missing:- none}"
        exit 0
    fi
    if [ -z "$missing" ]; then
        exit 0
    fi

    if [ "$(id -u)" -eq 0 ]; then
        SUDO=""
    elif command -v sudo >/dev/null 2>&1; then
        SUDO="sudo"
    else
        echo "install-ci-deps: need root to install:$missing" >&2
        exit 1
    fi

    echo "install-ci-deps: installing:$missing"
    log=$(mktemp "${TMPDIR:-/tmp}/install-ci-deps.XXXXXX")
    trap 'rm -f "$log"' EXIT

    export DEBIAN_FRONTEND=noninteractive
    # shellcheck disable=SC2086  # $missing is a word list on purpose
    if ! { $SUDO apt-get update -q &&
           $SUDO apt-get install -y -q --no-install-recommends $missing; } >"$log" 2>&1; then
        cat "$log" >&2
        echo "install-ci-deps: apt-get failed" >&2
        exit 1
    fi

    for tool in arm-none-eabi-gcc arm-none-eabi-nm arm-none-eabi-size qemu-system-arm clang; do
        if ! command -v "$tool" >/dev/null 2>&1; then
            echo "install-ci-deps: $tool still not on PATH after install" >&2
            exit 1
        fi
    done
}

main "$@"
