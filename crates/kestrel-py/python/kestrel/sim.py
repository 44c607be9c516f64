"""Simulation and Monte Carlo studies.

- :func:`simulate` -- one seeded realisation of a scenario as arrays.
- :func:`monte_carlo` -- per-run errors of one or more prefilter specs on
  given seeds; a run depends only on its seed.
- :func:`study` -- the ``kestrel compare --scenario`` table (prefilter x
  per-axis RMS, mean +- 95 % CI, horizontal improvement, group delay),
  with the seeds split into shards that run locally or on a Dask cluster
  (``client=``); the result is identical, bit for bit, whatever the shard
  size or number of workers.
"""

import math as _math

import numpy as _np

from . import _kestrel as _k
from . import signal as _signal

__all__ = ["simulate", "monte_carlo", "study", "format_table", "BUILT_IN"]

#: The built-in scenario names.
BUILT_IN = tuple(_k.built_in_scenarios())


def simulate(scenario, seed, duration=None):
    """One seeded realisation of ``scenario`` (a built-in name, a scenario
    JSON file or JSON text): ``{"imu", "gnss", "truth", "seed", "rate_hz"}``
    (IMU in body right-forward-up, lat/lon in radians). ``duration`` (s)
    shortens the motion."""
    return _k.simulate(str(scenario), int(seed), duration)


def monte_carlo(scenario, prefilter, seeds, duration=None):
    """Seeded runs of ``scenario`` with ``prefilter`` (a spec, or a list of
    specs) on ``seeds`` (an int n for seeds 1..n, or ascending seeds).

    For one spec returns ``{"seed": (n,), "rms": (n, 3), "max": (n, 3)}``
    (per-run ENU position error RMS and maximum, m); for a list,
    ``{spec: that dict}``. Runs go in parallel in Rust with the GIL
    released; each depends on its seed only.
    """
    if isinstance(seeds, int):
        seeds = range(1, seeds + 1)
    pre = prefilter if isinstance(prefilter, str) else [str(p) for p in prefilter]
    return _k.monte_carlo(str(scenario), pre, [int(s) for s in seeds], duration)


def _specs_with_baseline(prefilters):
    if isinstance(prefilters, str):
        prefilters = [prefilters]
    specs = ["none"]
    for p in prefilters:
        n = _signal.normalize_spec(p)
        if n not in specs:
            specs.append(n)
    return specs


def _shard(scenario, specs, seeds, duration):
    """One shard of a study (what a Dask worker runs): per spec the runs'
    seeds, rms and max."""
    return _k.monte_carlo(scenario, list(specs), list(seeds), duration)


def study(scenario, prefilters, runs=10, seed=1, client=None, shard_size=None,
          duration=None):
    """The ``kestrel compare --scenario SCENARIO --prefilter ... --runs RUNS
    --seed SEED`` study, sharded.

    ``prefilters``: a spec or a list (``none`` is always included first, as
    the baseline). The seeds ``seed .. seed + runs - 1`` are split into
    shards of ``shard_size`` consecutive seeds (default: about four shards
    per worker); each shard runs every spec on its seeds
    (:func:`monte_carlo`). With a ``dask.distributed.Client`` the shards are
    mapped over its workers and gathered; without one they run here, one
    after the other. The statistics are computed from the gathered per-run
    results in seed order by the CLI's own Rust code, so the table equals
    ``kestrel compare``'s and does not depend on the sharding.

    Returns ``{"scenario", "runs", "seed", "rows", "per_run", "shards",
    "shard_size"}``; ``rows`` as ``kestrel compare --json`` (``spec``,
    ``rms_mean_m``, ``rms_ci95_m``, ``improvement_h_pct``,
    ``group_delay_ms``) plus ``max_mean_m`` / ``max_ci95_m``. See
    :func:`format_table` for the printed table.
    """
    runs = int(runs)
    seed = int(seed)
    if runs < 1:
        raise _k.KestrelError(f"invalid runs {runs}: expected 1 to 100000")
    specs = _specs_with_baseline(prefilters)
    scenario = str(scenario)
    name = _k.scenario_name(scenario)
    rate = _k.scenario_rate(scenario)
    seeds = list(range(seed, seed + runs))
    if shard_size is None:
        workers = 1
        if client is not None:
            workers = max(1, len(client.scheduler_info().get("workers", {})))
        shard_size = max(1, _math.ceil(runs / (4 * workers)))
    shard_size = int(shard_size)
    if shard_size < 1:
        raise _k.KestrelError(f"invalid shard_size {shard_size}: expected >= 1")
    shards = [seeds[i:i + shard_size] for i in range(0, runs, shard_size)]
    if client is None:
        parts = [_shard(scenario, specs, s, duration) for s in shards]
    else:
        n = len(shards)
        futures = client.map(_shard, [scenario] * n, [specs] * n, shards, [duration] * n,
                             pure=False)
        parts = client.gather(futures)
    per_run = {}
    for sp in specs:
        s = _np.concatenate([p[sp]["seed"] for p in parts])
        if s.tolist() != seeds:
            raise _k.KestrelError("study: the gathered shards do not cover the seeds in order")
        per_run[sp] = {
            "seed": s,
            "rms": _np.concatenate([p[sp]["rms"] for p in parts]),
            "max": _np.concatenate([p[sp]["max"] for p in parts]),
        }
    stats = [_k.statistics(seeds, per_run[sp]["rms"], per_run[sp]["max"]) for sp in specs]

    def h(v):
        return _math.sqrt(v[0] * v[0] + v[1] * v[1])

    base = h(stats[0]["rms_mean_m"])
    rows = []
    for sp, st in zip(specs, stats):
        rows.append({
            "spec": sp,
            "rms_mean_m": st["rms_mean_m"],
            "rms_ci95_m": st["rms_ci95_m"],
            "improvement_h_pct": (base - h(st["rms_mean_m"])) / base * 100.0,
            "group_delay_ms": _signal.delay_ms(sp, rate),
            "max_mean_m": st["max_mean_m"],
            "max_ci95_m": st["max_ci95_m"],
        })
    return {
        "scenario": name,
        "runs": runs,
        "seed": seed,
        "rows": rows,
        "per_run": per_run,
        "shards": len(shards),
        "shard_size": shard_size,
    }


def format_table(result):
    """The table ``kestrel compare`` prints, from a :func:`study` result."""
    runs, seed = result["runs"], result["seed"]
    lines = [
        f"{result['scenario']} ({runs} runs per spec, seeds {seed}..{seed + runs - 1})",
        f"{'prefilter':<22} {'E RMS [m]':>16} {'N RMS [m]':>16} {'U RMS [m]':>16} "
        f"{'dH [%]':>9} {'delay[ms]':>10}",
    ]
    for r in result["rows"]:
        m, c = r["rms_mean_m"], r["rms_ci95_m"]
        cells = [f"{m[i]:.3f} +- {c[i]:.3f}" for i in range(3)]
        lines.append(
            f"{r['spec']:<22} {cells[0]:>16} {cells[1]:>16} {cells[2]:>16} "
            f"{r['improvement_h_pct']:>+9.1f} {r['group_delay_ms']:>10.1f}")
    return "\n".join(lines)
