#!/usr/bin/env python3
"""Write welch_golden.json: scipy.signal.welch of a deterministic test signal.

Made with python 3.11, numpy 2.4.6, scipy 1.17.1. Regenerate from the
repository root: `python3 crates/kestrel-signal/tests/golden/generate_welch.py`.
The signal is x[n] = sin(2 pi 12.5 n / 100) + 0.3 sin(2 pi 31 n / 100) + u[n],
u from a 64-bit LCG so that the Rust test can regenerate it bit for bit; the
JSON stores x anyway.
"""
import json
import os

import numpy as np
import scipy
from scipy import signal

fs = 100.0
n = 3000
state = 12345
u = []
for _ in range(n):
    state = (state * 6364136223846793005 + 1442695040888963407) % (1 << 64)
    u.append(((state >> 11) / float(1 << 53)) - 0.5)
k = np.arange(n)
x = np.sin(2 * np.pi * 12.5 * k / fs) + 0.3 * np.sin(2 * np.pi * 31.0 * k / fs) + np.array(u)
out = {"scipy_version": scipy.__version__, "fs": fs, "x": x.tolist(), "cases": []}
for nperseg in (64, 256, 1000):
    f, p = signal.welch(x, fs=fs, window="hann", nperseg=nperseg, noverlap=nperseg // 2, detrend="constant", scaling="density")
    out["cases"].append({"nperseg": nperseg, "freqs": f.tolist(), "psd": p.tolist()})
here = os.path.dirname(os.path.abspath(__file__))
with open(os.path.join(here, "welch_golden.json"), "w") as fh:
    json.dump(out, fh)
print("wrote welch_golden.json")
