#!/usr/bin/env bash
# Regenerate docs/performance.md: all criterion targets, the Python references
# (scipy sosfilt, filterpy), then the tables. Run from the repository root:
#   bash benches/reference/performance.sh
set -euo pipefail
cd "$(dirname "$0")/../.."
cargo bench --features faer --bench estimate -- --warm-up-time 1 --measurement-time 3
cargo bench --bench signal -- --warm-up-time 1 --measurement-time 2
cargo bench --bench pipeline
python3 benches/reference/measure.py > target/criterion/reference.json
python3 benches/reference/tables.py > docs/performance.md
echo "wrote docs/performance.md"
