#!/usr/bin/env bash
# Regenerate docs/performance.md: all criterion targets (portable build), the
# headline benchmarks again in a `-C target-cpu=native` build (its own target
# directory), the Python references (scipy sosfilt, filterpy), then the
# tables, and ROUNDS (default 5) interleaved rounds of references and headline
# benchmarks, for the ratios and for medians over a few minutes of this
# drifting machine. Run from the repository root (about 22 minutes on 2 cores):
#   bash benches/reference/performance.sh
# Set SKIP_NATIVE=1 to leave the native build out.
set -euo pipefail
cd "$(dirname "$0")/../.."
cargo bench --features faer --bench estimate -- --warm-up-time 1 --measurement-time 3
cargo bench --bench signal -- --warm-up-time 1 --measurement-time 2
cargo bench --bench pipeline
if [ -z "${SKIP_NATIVE:-}" ]; then
  export CARGO_TARGET_DIR=target/native RUSTFLAGS="-C target-cpu=native"
  cargo bench --features faer --bench estimate -- --warm-up-time 1 --measurement-time 3 'kalman/.*/18$|ins18'
  cargo bench --bench signal -- --warm-up-time 1 --measurement-time 2 'butter:4:10/bank'
  cargo bench --bench pipeline -- 'drive0708_end_to_end/none'
  unset CARGO_TARGET_DIR RUSTFLAGS
fi
python3 benches/reference/measure.py > target/criterion/reference.json
# ROUNDS rounds of (Python references, then the headline benchmarks, saved
# as criterion baseline roundN): each ratio compares measurements taken
# within seconds of each other, and each target is judged on the median over
# the rounds (minutes apart), quoted with its range.
for r in $(seq 1 "${ROUNDS:-5}"); do
  python3 benches/reference/measure.py > "target/criterion/reference_round$r.json"
  cargo bench --features faer --bench estimate -- --warm-up-time 0.5 --measurement-time 1.5 \
    --save-baseline "round$r" \
    'kalman/predict(_update(_factored)?)?/simd/18$|ins18_covariance/(structured_kernel|filter_predict)$'
  cargo bench --bench signal -- --warm-up-time 0.5 --measurement-time 1.5 \
    --save-baseline "round$r" 'butter:4:10/bank_block'
  cargo bench --bench pipeline -- --warm-up-time 1 --save-baseline "round$r" 'drive0708_end_to_end/none'
done
python3 benches/reference/tables.py > docs/performance.md
echo "wrote docs/performance.md"
