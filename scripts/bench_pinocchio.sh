#!/usr/bin/env bash
# Times Pinocchio's C++ RNEA/CRBA/ABA on the M-16iB preset, then the kvs equivalents with a
# matching batch timer, in one run so the ratio is measured side by side on this machine.
# Needs: pip install pin cmeel-eigen cmeel-urdfdom-headers (headers and libraries come with the wheels).
set -euo pipefail
cd "$(dirname "$0")/.."
PREFIX="$(python3 -c 'import pinocchio, pathlib; print(pathlib.Path(pinocchio.__file__).resolve().parents[4])')"
OUT=target/pinocchio-bench
mkdir -p "$OUT"
g++ -O3 -DNDEBUG -std=c++17 -DBOOST_MPL_LIMIT_LIST_SIZE=30 -DBOOST_MPL_LIMIT_VECTOR_SIZE=30 -DBOOST_FUSION_INVOKE_MAX_ARITY=12 -DBOOST_MPL_CFG_NO_PREPROCESSED_HEADERS -DPINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION benches/pinocchio/rnea_bench.cpp -o "$OUT/rnea_bench" \
  -I"$PREFIX/include" -I"$PREFIX/include/eigen3" -I"$PREFIX/include/urdfdom_headers" -L"$PREFIX/lib" -Wl,-rpath,"$PREFIX/lib" \
  -lpinocchio_parsers -lpinocchio_default -lurdfdom_model -lboost_filesystem -lboost_serialization -w
"$OUT/rnea_bench" crates/kvs-core/models/m16ib.urdf
cargo run --release --quiet --example batch_timing
