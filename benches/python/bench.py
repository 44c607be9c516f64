#!/usr/bin/env python3
"""Kestrel's Python bindings against filterpy and scipy, side by side in one run.

- KalmanFilter: ``kestrel.estimate.KalmanFilter`` (backends ``auto``, the
  default, ``faer`` and ``nalgebra``) vs ``filterpy.kalman.KalmanFilter`` at
  N = 6 / 18 / 100 states (3 / 6 / 10 measurements), one ``predict()`` +
  ``update(z)`` per step, called from Python.
- Prefilter: ``kestrel.signal.Prefilter("butter:4:10", 100, 6).process`` vs
  ``scipy.signal.sosfilt`` (same sections, axis 0) on (100000, 6) blocks.

Medians over repeats; ratios are filterpy / kestrel and scipy / kestrel
(higher: kestrel faster). Prints the machine (lscpu model name, cores).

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


def time_kf(cls, n, m, steps, repeats, **kw):
    rng = np.random.default_rng(2)
    zs = [rng.standard_normal((m, 1)) for _ in range(steps)]
    per_step = []
    for _ in range(repeats):
        kf = make(cls, n, m, **kw)
        t = time.perf_counter()
        for z in zs:
            kf.predict()
            kf.update(z)
        per_step.append((time.perf_counter() - t) / steps)
    return statistics.median(per_step)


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
        steps = 200 if a.quick else (2000 if n < 100 else 300)
        fp = time_kf(FpKalmanFilter, n, m, steps, reps)
        row = {"n": n, "m": m, "filterpy_us": fp * 1e6}
        line = f"{f'N = {n}, M = {m}':<24} {fp * 1e6:>14.2f}"
        for b in BACKENDS:
            t = time_kf(KalmanFilter, n, m, steps, reps, backend=b)
            row[f"{b}_us"] = t * 1e6
            row[f"{b}_ratio"] = fp / t
            line += f" {t * 1e6:>16.2f} {fp / t:>6.1f}"
        res["kalman"].append(row)
        print(line)
    x = np.random.default_rng(3).standard_normal((100_000, 6))
    sos = design("butter", order=4, cutoff=10.0, fs=100.0)
    pf = Prefilter("butter:4:10", fs=100.0, channels=6)
    pf.process(x)
    ss.sosfilt(sos, x, axis=0)
    t_sp = time_block(lambda: ss.sosfilt(sos, x, axis=0), 3 * reps)
    t_k = time_block(lambda: pf.process(x), 3 * reps)
    res["prefilter"] = {"block": [100_000, 6], "spec": "butter:4:10", "sosfilt_ms": t_sp * 1e3,
                        "kestrel_ms": t_k * 1e3, "ratio": t_sp / t_k}
    print(f"{'Prefilter butter:4:10':<24} {'sosfilt [ms]':>14} {'kestrel [ms]':>16} {'ratio':>6}")
    print(f"{'(100000, 6) block':<24} {t_sp * 1e3:>14.3f} {t_k * 1e3:>16.3f} {t_sp / t_k:>6.1f}")
    load = open("/proc/loadavg").read().split()[:3] if platform.system() == "Linux" else []
    res["loadavg"] = load
    print(f"load average during the run: {' '.join(load)}")
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(res, fh, indent=2)


if __name__ == "__main__":
    main()
