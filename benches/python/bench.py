#!/usr/bin/env python3
"""Kestrel's Python bindings against filterpy and scipy, side by side in one run.

- KalmanFilter: ``kestrel.estimate.KalmanFilter`` (backends ``auto``, the
  default, ``faer`` and ``nalgebra``) vs ``filterpy.kalman.KalmanFilter`` at
  N = 6 / 18 / 100 states (3 / 6 / 10 measurements), one ``predict()`` +
  ``update(z)`` per step, called from Python.
- Prefilter: ``kestrel.signal.Prefilter("butter:4:10", 100, 6).process`` vs
  ``scipy.signal.sosfilt`` (same sections, axis 0) on (100000, 6) blocks.

Medians over repeats; in every repeat the contenders run in turn, and the
ratios (filterpy / kestrel, scipy / kestrel; higher: kestrel faster) are the
medians of the per-repeat ratios, so that a change of machine load between
repeats hits both sides. Prints the machine (lscpu model name, cores) and the
load average.

    python benches/python/bench.py [--json out.json] [--quick]
"""

import argparse
import json
import platform
import statistics
import subprocess
import time

import numpy as np
from filterpy.kalman import KalmanFilter as FpKalmanFilter
from scipy import signal as ss

import kestrel
from kestrel.estimate import KalmanFilter
from kestrel.signal import Prefilter, design


#: The KalmanFilter backends timed: the default first.
BACKENDS = ("auto", "faer", "nalgebra")


def machine():
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, check=True).stdout
        info = dict(line.split(":", 1) for line in out.splitlines() if ":" in line)
        return {k: info[k].strip() for k in ("Model name", "CPU(s)", "Thread(s) per core")
                if k in info}
    except (OSError, subprocess.CalledProcessError):
        return {"Model name": platform.processor() or platform.machine()}


def model(n, m, seed=1):
    rng = np.random.default_rng(seed)
    f = np.eye(n) + 0.05 * rng.standard_normal((n, n)) / np.sqrt(n)
    f *= 0.99 / np.max(np.abs(np.linalg.eigvals(f)))
    b = rng.standard_normal((n, n))
    q = 0.01 * b @ b.T / n + 1e-3 * np.eye(n)
    h = rng.standard_normal((m, n))
    r = 0.5 * np.eye(m)
    return f, q, h, r


def make(cls, n, m, **kw):
    f, q, h, r = model(n, m)
    kf = cls(dim_x=n, dim_z=m, **kw)
    kf.x = np.zeros((n, 1))
    kf.F, kf.Q, kf.H, kf.R = f, q, h, r
    kf.P *= 10.0
    return kf


def kf_step_time(kf, zs):
    """Seconds per predict + update over the measurements zs."""
    t = time.perf_counter()
    for z in zs:
        kf.predict()
        kf.update(z)
    return (time.perf_counter() - t) / len(zs)


def time_kf_interleaved(n, m, steps, repeats):
    """Per step times of filterpy and each backend, the contenders run in turn
    within every repeat (so that a change of machine load hits all of them);
    returns the medians and the median of the per-repeat ratios."""
    rng = np.random.default_rng(2)
    zs = [rng.standard_normal((m, 1)) for _ in range(steps)]
    times = {"filterpy": []}
    ratios = {b: [] for b in BACKENDS}
    for b in BACKENDS:
        times[b] = []
    for _ in range(repeats):
        fp = kf_step_time(make(FpKalmanFilter, n, m), zs)
        times["filterpy"].append(fp)
        for b in BACKENDS:
            t = kf_step_time(make(KalmanFilter, n, m, backend=b), zs)
            times[b].append(t)
            ratios[b].append(fp / t)
    med = {k: statistics.median(v) for k, v in times.items()}
    return med, {b: statistics.median(v) for b, v in ratios.items()}


def time_block(f, repeats):
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        f()
        ts.append(time.perf_counter() - t)
    return statistics.median(ts)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", help="also write the figures to this file")
    ap.add_argument("--quick", action="store_true", help="fewer repeats (a smoke run)")
    a = ap.parse_args()
    reps = 3 if a.quick else 9
    res = {"machine": machine(), "kestrel": kestrel.__version__,
           "numpy": np.__version__, "scipy": ss.__name__ and __import__("scipy").__version__,
           "kalman": [], "prefilter": {}}
    print(f"machine: {res['machine']}")
    print(f"{'KalmanFilter predict+update':<24} {'filterpy [us]':>14} "
          + "".join(f"{f'{b} [us]':>16} {'ratio':>6}" for b in BACKENDS))
    for n, m in ((6, 3), (18, 6), (100, 10)):
        steps = 200 if a.quick else (1000 if n < 100 else 100)
        med, ratio = time_kf_interleaved(n, m, steps, reps)
        row = {"n": n, "m": m, "filterpy_us": med["filterpy"] * 1e6}
        line = f"{f'N = {n}, M = {m}':<24} {med['filterpy'] * 1e6:>14.2f}"
        for b in BACKENDS:
            row[f"{b}_us"] = med[b] * 1e6
            row[f"{b}_ratio"] = ratio[b]
            line += f" {med[b] * 1e6:>16.2f} {ratio[b]:>6.1f}"
        res["kalman"].append(row)
        print(line)
    x = np.random.default_rng(3).standard_normal((100_000, 6))
    sos = design("butter", order=4, cutoff=10.0, fs=100.0)
    pf = Prefilter("butter:4:10", fs=100.0, channels=6)
    pf.process(x)
    ss.sosfilt(sos, x, axis=0)
    t_sp, t_k, r = [], [], []
    for _ in range(3 * reps):
        a_ = time_block(lambda: ss.sosfilt(sos, x, axis=0), 1)
        b_ = time_block(lambda: pf.process(x), 1)
        t_sp.append(a_)
        t_k.append(b_)
        r.append(a_ / b_)
    t_sp, t_k, ratio_pf = statistics.median(t_sp), statistics.median(t_k), statistics.median(r)
    res["prefilter"] = {"block": [100_000, 6], "spec": "butter:4:10", "sosfilt_ms": t_sp * 1e3,
                        "kestrel_ms": t_k * 1e3, "ratio": ratio_pf}
    print(f"{'Prefilter butter:4:10':<24} {'sosfilt [ms]':>14} {'kestrel [ms]':>16} {'ratio':>6}")
    print(f"{'(100000, 6) block':<24} {t_sp * 1e3:>14.3f} {t_k * 1e3:>16.3f} {ratio_pf:>6.1f}")
    load = open("/proc/loadavg").read().split()[:3] if platform.system() == "Linux" else []
    res["loadavg"] = load
    print(f"load average during the run: {' '.join(load)}")
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(res, fh, indent=2)


if __name__ == "__main__":
    main()
