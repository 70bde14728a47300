#!/usr/bin/env bash
# The distributable wheel of the Python package: one abi3 wheel (CPython >= 3.9) tagged
# manylinux2014 (glibc >= 2.17: Ubuntu 20.04/22.04/24.04, Debian 11-13, RHEL 8/9), linked
# against glibc 2.17 by zig (from PyPI), so it does not depend on this machine's glibc.
#   scripts/build_wheel.sh [OUT_DIR]       -> OUT_DIR/kvs_servo-<v>-cp39-abi3-manylinux2014_x86_64...whl
# OUT_DIR (default dist/ in the repository) absolute, or relative to the directory it is run from.
# `pip install ./crates/kvs-py` (the README's) builds for this machine only.
set -euo pipefail
out="$(realpath -m "${1:-$(dirname "$0")/../dist}")"
cd "$(dirname "$0")/.."
python3 -m pip install --quiet --disable-pip-version-check --root-user-action=ignore "maturin>=1.8,<2" ziglang
cd crates/kvs-py
maturin build --release --zig --compatibility manylinux2014 -o "$out"
