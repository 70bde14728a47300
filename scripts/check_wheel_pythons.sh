#!/usr/bin/env bash
# Installs the wheel of scripts/build_wheel.sh in Debian 11 (CPython 3.9, glibc 2.31) and
# Debian 13 (CPython 3.13) root filesystems made by debootstrap, and runs a smoke test there
# (dynamics identities, a simulated run with an MCAP log, a gymnasium episode, a bad-shape
# error). Needs root, debootstrap and the Debian and PyPI registries; ~5 min the first time.
#   sudo scripts/check_wheel_pythons.sh dist/kvs_servo-*.whl [/var/tmp/kvs-chroots]
set -euo pipefail
wheel="$(readlink -f "$1")"
base="${2:-/var/tmp/kvs-chroots}"
here="$(cd "$(dirname "$0")" && pwd)"
mkdir -p "$base"
for suite in bullseye trixie; do
  root="$base/$suite"
  if [ ! -x "$root/venv/bin/python" ]; then
    debootstrap --variant=minbase --include=python3,python3-pip,python3-venv "$suite" "$root" http://deb.debian.org/debian
    cp /etc/resolv.conf "$root/etc/resolv.conf"
    mkdir -p "$root/etc/ssl/certs" && cp /etc/ssl/certs/ca-certificates.crt "$root/etc/ssl/certs/"
    chroot "$root" /bin/sh -c "python3 -m venv /venv && /venv/bin/pip install -q --upgrade pip"
  fi
  mountpoint -q "$root/proc" || mount -t proc proc "$root/proc"
  mountpoint -q "$root/dev" || mount --bind /dev "$root/dev"
  mkdir -p "$root/wheels" && cp "$wheel" "$root/wheels/"
  cp "$here/wheel_smoke.py" "$root/smoke.py"
  chroot "$root" /bin/sh -c "/venv/bin/pip install -q --force-reinstall /wheels/$(basename "$wheel") && /venv/bin/python /smoke.py"
done
