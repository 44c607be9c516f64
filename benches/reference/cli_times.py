#!/usr/bin/env python3
"""Wall times of what a user waits for, for docs/performance.md: the
100-run paper-vehicle Monte Carlo (`kestrel compare`) on 1 and 2 threads
(rayon's RAYON_NUM_THREADS), twice each, interleaved, with a check that every
thread count prints the same table; then one `kestrel report` (default runs)
into a temporary directory. Prints one JSON object.

Run from the repository root after `cargo build --release -p kestrel-cli`:
`python3 benches/reference/cli_times.py target/release/kestrel`.
"""
import json
import os
import subprocess
import sys
import tempfile
import time

RUNS = 100


def timed(cmd, threads=None):
    env = dict(os.environ)
    if threads:
        env["RAYON_NUM_THREADS"] = str(threads)
    t = time.perf_counter()
    out = subprocess.run(cmd, env=env, check=True, capture_output=True, text=True).stdout
    return time.perf_counter() - t, out


def main():
    kestrel = sys.argv[1] if len(sys.argv) > 1 else "target/release/kestrel"
    mc = [kestrel, "compare", "--scenario", "paper-vehicle", "--prefilter", "none",
          "--runs", str(RUNS)]
    walls = {1: [], 2: []}
    tables = set()
    for _ in range(2):
        for threads in (1, 2):
            wall, out = timed(mc, threads)
            walls[threads].append(wall)
            tables.add(out)
    with tempfile.TemporaryDirectory() as d:
        report_s, _ = timed([kestrel, "report", "--out", d, "--quiet"])
    print(json.dumps({
        "command": " ".join(["kestrel"] + mc[1:]),
        "runs": RUNS,
        "monte_carlo": [{"threads": t, "wall_s": w, "runs_per_s": [RUNS / x for x in w]}
                        for t, w in walls.items()],
        "same_table_every_thread_count": len(tables) == 1,
        "report_s": report_s,
    }))


if __name__ == "__main__":
    main()
