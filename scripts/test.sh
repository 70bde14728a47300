#!/usr/bin/env bash
# The whole test suite. Installs the Python test dependencies it needs if they are missing.
set -euo pipefail
cd "$(dirname "$0")/.."

# Always ask pip: it is a no-op when everything is present, and catches a missing example-robot-data
# (which has no importable module to probe).
python3 -m pip install --quiet --disable-pip-version-check --root-user-action=ignore pin example-robot-data numpy pytest mcap jsonschema matplotlib pandas gymnasium tqdm ray opencv-contrib-python-headless

echo "== cargo test (workspace, all features)"
cargo test --workspace --all-features
echo "== the end-to-end process tests again, with two CPU-bound busy loops beside them"
# (the lockstep runs tick on the plant's stamps, so a loaded machine slows them, it does not
# change their result)
busy() { while :; do :; done; }
busy & B1=$!
busy & B2=$!
trap 'kill $B1 $B2 2>/dev/null || true' EXIT
# (--workspace --all-features: the same feature set as above, so nothing is rebuilt)
cargo test --workspace --all-features --test e2e --test e2e_vision
kill $B1 $B2 2>/dev/null || true
trap - EXIT
echo "== no_std build of kvs-core"
cargo check -p kvs-core --no-default-features
echo "== kvs-core's doctests without the qp feature (features are additive: the downstream code"
echo "   of the Law and Telemetry examples compiles with and without it)"
cargo test -p kvs-core --doc
echo "== cargo package: kvs-core built from its package; kvs-vision, kvs-sim, kvs-ipc packaged together"
echo "   (their file lists and metadata; their build is the workspace's, above)"
cargo package -p kvs-core --allow-dirty --quiet
cargo package -p kvs-core -p kvs-vision -p kvs-sim -p kvs-ipc --allow-dirty --no-verify --quiet
echo "== Python package kvs (crates/kvs-py, built by maturin with the dev profile)"
# The tests check what the package does, not how fast: the dev profile reuses the dependencies the
# workspace's tests built above (a release build compiles all of them again, about 4 minutes here).
# The wheel users install is the release one (scripts/build_wheel.sh).
MATURIN_PEP517_ARGS="--profile dev" \
    python3 -m pip install --quiet --disable-pip-version-check --root-user-action=ignore ./crates/kvs-py
echo "== Python checks: Pinocchio cross-check, MCAP log and plots read back, the kvs package"
cargo build --quiet --workspace --all-features --example crosscheck --example m16ib_swinging --bins
python3 -m pytest -q tests/python
