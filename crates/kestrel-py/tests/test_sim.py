"""kestrel.sim: runs depend on their seed only; the study equals `kestrel
compare`'s table, and is the same bit for bit whatever the sharding, locally
or on a Dask cluster of 2 local workers."""

import subprocess

import numpy as np
import pytest

import kestrel
from kestrel import sim

SCENARIO = "paper-vehicle"
SPECS = ["butter:2:10", "bessel:4:10"]
RUNS = 6


def same(a, b):
    """Bit-for-bit equality of two study results."""
    assert [r["spec"] for r in a["rows"]] == [r["spec"] for r in b["rows"]]
    for ra, rb in zip(a["rows"], b["rows"]):
        for k in ("rms_mean_m", "rms_ci95_m", "max_mean_m", "max_ci95_m"):
            assert np.array_equal(np.array(ra[k]), np.array(rb[k])), k
        assert ra["improvement_h_pct"] == rb["improvement_h_pct"]
        assert ra["group_delay_ms"] == rb["group_delay_ms"]
    for sp in a["per_run"]:
        for k in ("seed", "rms", "max"):
            assert np.array_equal(a["per_run"][sp][k], b["per_run"][sp][k])


@pytest.fixture(scope="module")
def local():
    return sim.study(SCENARIO, SPECS, runs=RUNS, seed=1, shard_size=RUNS)


def test_run_depends_on_its_seed_only():
    a = sim.monte_carlo(SCENARIO, "butter:2:10", [3, 4, 5])
    b = sim.monte_carlo(SCENARIO, "butter:2:10", [5])
    c = sim.monte_carlo(SCENARIO, ["none", "butter:2:10"], [1, 3, 5, 9])
    assert np.array_equal(a["rms"][2], b["rms"][0])
    assert np.array_equal(c["butter:2:10"]["rms"][2], b["rms"][0])
    assert list(c) == ["none", "butter:2:10"]
    assert not np.array_equal(a["rms"][0], a["rms"][1])


@pytest.mark.parametrize("shard_size", [1, 4])
def test_sharding_does_not_change_the_result(local, shard_size):
    s = sim.study(SCENARIO, SPECS, runs=RUNS, seed=1, shard_size=shard_size)
    assert s["shards"] == -(-RUNS // shard_size)
    same(s, local)


def test_table_equals_kestrel_compare(local, kestrel_bin, root):
    args = [kestrel_bin, "compare", "--scenario", SCENARIO, "--runs", str(RUNS), "--seed", "1",
            "--quiet"]
    for sp in SPECS:
        args += ["--prefilter", sp]
    out = subprocess.run(args, cwd=root, check=True, capture_output=True, text=True).stdout
    assert sim.format_table(local) == out.strip("\n")


def test_dask_two_workers_equals_local(local):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        for shard_size in (None, 1, 4):
            same(sim.study(SCENARIO, SPECS, runs=RUNS, seed=1, client=client,
                           shard_size=shard_size), local)


def test_simulate_and_errors():
    d = sim.simulate(SCENARIO, 3, duration=20.0)
    assert d["imu"]["gyro"].shape == (d["imu"]["t"].size, 3)
    assert d["truth"]["q_nb"].shape[1] == 4 and d["gnss"]["t"].size > 0
    e = sim.simulate(SCENARIO, 3, duration=20.0)
    assert np.array_equal(d["imu"]["accel"], e["imu"]["accel"])
    with pytest.raises(kestrel.KestrelError, match="unknown scenario 'nope'"):
        sim.study("nope", SPECS, runs=2)
    with pytest.raises(ValueError, match="ascending"):
        sim.monte_carlo(SCENARIO, "none", [2, 1])
