#!/usr/bin/env python3
"""Reference timings for docs/performance.md: scipy.signal.sosfilt (4th-order
Butterworth, 6 channels) and filterpy's KalmanFilter (18 states, 6
measurements, predict + update). Run on the same machine as `cargo bench`:
`python3 benches/reference/measure.py` (needs numpy, scipy, filterpy).
Prints one JSON object.
"""
import json
import time

import numpy as np
import scipy
from scipy import signal


def best_of(f, repeat=7):
    ts = []
    for _ in range(repeat):
        t = time.perf_counter()
        f()
        ts.append(time.perf_counter() - t)
    return float(np.median(ts))


out = {"numpy": np.__version__, "scipy": scipy.__version__}
rng = np.random.default_rng(1)
x = rng.standard_normal((6, 100_000))
sos = signal.butter(4, 10.0, output="sos", fs=100.0)
t = best_of(lambda: signal.sosfilt(sos, x, axis=1))
out["sosfilt_butter4_6ch_msamples_per_s"] = x.size / t / 1e6

try:
    import filterpy
    from filterpy.kalman import KalmanFilter

    n, m = 18, 6
    kf = KalmanFilter(dim_x=n, dim_z=m)
    a = rng.uniform(-1, 1, (n, n))
    kf.F = np.eye(n) * 0.9 + a * 0.05 / n
    kf.Q = np.eye(n) * 1e-3
    kf.H = rng.uniform(-1, 1, (m, n))
    kf.R = np.eye(m)
    kf.P = np.eye(n) * 10
    z = rng.uniform(-1, 1, m)
    steps = 2000

    def run():
        for _ in range(steps):
            kf.predict()
            kf.update(z)

    out["filterpy"] = filterpy.__version__
    out["filterpy_18_predict_update_us"] = best_of(run, 5) / steps * 1e6
except ImportError:
    out["filterpy"] = None
print(json.dumps(out))
