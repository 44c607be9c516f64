#!/usr/bin/env bash
# Regenerate docs/performance.md: all criterion targets (portable build), the
# headline benchmarks again in a `-C target-cpu=native` build (its own target
# directory), the Python references (scipy sosfilt, filterpy), then the
# tables, and ROUNDS (default 5) interleaved rounds of references and headline
# benchmarks, for the ratios and for medians over a few minutes of this
# drifting machine, then the CLI's Monte Carlo and report times
# (benches/reference/cli_times.py). Run from the repository root (about 25
# minutes on 2 cores):
#   bash benches/reference/performance.sh
# Set SKIP_NATIVE=1 to leave the native build out.
# PYTHON names the interpreter with numpy, scipy and filterpy (default python3).
set -euo pipefail
cd "$(dirname "$0")/../.."
py="${PYTHON:-python3}"
target="${CARGO_TARGET_DIR:-target}"
# The measured roofline first: every GFLOP/s figure is a fraction of it.
cargo bench --bench roofline
cargo bench --features faer --bench estimate -- --warm-up-time 1 --measurement-time 3
cargo bench --bench signal -- --warm-up-time 1 --measurement-time 2
cargo bench --bench pipeline
if [ -z "${SKIP_NATIVE:-}" ]; then
  # In a subshell: the portable runs below keep the caller's target directory.
  (
    export CARGO_TARGET_DIR=target/native RUSTFLAGS="-C target-cpu=native"
    cargo bench --features faer --bench estimate -- --warm-up-time 1 --measurement-time 3 'kalman/.*/18$|ins18'
    cargo bench --bench signal -- --warm-up-time 1 --measurement-time 2 'butter:4:10/bank'
    cargo bench --bench pipeline -- 'drive0708_end_to_end/none'
  )
fi
"$py" benches/reference/measure.py > "$target/criterion/reference.json"
# ROUNDS rounds of (Python references, then the headline benchmarks, saved
# as criterion baseline roundN): each ratio compares measurements taken
# within seconds of each other, and each target is judged on the median over
# the rounds (minutes apart), quoted with its range.
for r in $(seq 1 "${ROUNDS:-5}"); do
  "$py" benches/reference/measure.py > "$target/criterion/reference_round$r.json"
  cargo bench --features faer --bench estimate -- --warm-up-time 0.5 --measurement-time 1.5 \
    --save-baseline "round$r" \
    'kalman/predict(_update(_factored)?)?/simd/18$|ins18_covariance/(structured_kernel|filter_predict)$'
  cargo bench --bench signal -- --warm-up-time 0.5 --measurement-time 1.5 \
    --save-baseline "round$r" 'butter:4:10/bank_block'
  cargo bench --bench pipeline -- --warm-up-time 1 --save-baseline "round$r" 'drive0708_end_to_end/none'
done
# What a user waits for: the Monte Carlo on 1 and 2 threads and the report.
cargo build --release -p kestrel-cli
"$py" benches/reference/cli_times.py "$target/release/kestrel" > "$target/criterion/cli_times.json"
"$py" benches/reference/tables.py > docs/performance.md
echo "wrote docs/performance.md"
