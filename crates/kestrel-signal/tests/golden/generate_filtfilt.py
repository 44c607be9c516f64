#!/usr/bin/env python3
"""Write filtfilt_golden.json: scipy's zero-phase filtering with its default pad.

Made with: python 3.11.7, numpy 2.4.6, scipy 1.17.1 (`pip install numpy scipy` into a
fresh venv; the versions are also recorded in the JSON).
Regenerate from the repository root:
    python3 -m venv /tmp/venv-sig && /tmp/venv-sig/bin/pip install numpy scipy
    /tmp/venv-sig/bin/python crates/kestrel-signal/tests/golden/generate_filtfilt.py
Each case is a prefilter spec, the designs scipy makes of it, the pad length
scipy uses by default, and `sosfiltfilt(sos, x)` (IIR specs) or
`filtfilt(b, a, x)` (fir, ma, ema) with no padlen argument. The test
../golden.rs (`filtfilt_default_matches_scipy`) builds the same spec at run
time and calls `filtfilt_default`.
"""
import json
import os

import numpy as np
import scipy
from scipy import signal

FS = 100.0
rng = np.random.default_rng(20240618)
t = np.arange(240) / FS
# An accelerometer-like axis: offset, 1.5 Hz motion, a 31 Hz vibration line, noise.
x = 9.81 + 0.8 * np.sin(2 * np.pi * 1.5 * t) + 0.3 * np.sin(2 * np.pi * 31.0 * t) \
    + 0.05 * rng.standard_normal(t.size)


def sos_padlen(sos):
    # scipy.signal.sosfiltfilt's default (scipy/signal/_signaltools.py).
    n_sections = sos.shape[0]
    ntaps = 2 * n_sections + 1
    ntaps -= min((sos[:, 2] == 0).sum(), (sos[:, 5] == 0).sum())
    return int(3 * ntaps)


cases = []
for spec, sos in (
    ("butter:4:10", signal.butter(4, 10.0, output="sos", fs=FS)),
    ("cheby1:3:1:10", signal.cheby1(3, 1.0, 10.0, output="sos", fs=FS)),
    ("bessel:5:15", signal.bessel(5, 15.0, output="sos", norm="phase", fs=FS)),
    ("butter:1:20", signal.butter(1, 20.0, output="sos", fs=FS)),
):
    cases.append({"spec": spec, "kind": "sos", "padlen": sos_padlen(sos),
                  "y": signal.sosfiltfilt(sos, x).tolist()})

alpha = 1.0 - np.exp(-2.0 * np.pi * 8.0 / FS)
for spec, b, a in (
    ("fir:31:10", signal.firwin(31, 10.0, fs=FS), np.array([1.0])),
    ("ma:5", np.full(5, 1.0 / 5), np.array([1.0])),
    ("ema:8", np.array([alpha]), np.array([1.0, alpha - 1.0])),
):
    cases.append({"spec": spec, "kind": "ba", "padlen": int(3 * max(len(a), len(b))),
                  "y": signal.filtfilt(b, a, x).tolist()})

out = {"scipy_version": scipy.__version__, "numpy_version": np.__version__, "fs": FS,
       "x": x.tolist(), "cases": cases}
here = os.path.dirname(os.path.abspath(__file__))
with open(os.path.join(here, "filtfilt_golden.json"), "w") as f:
    json.dump(out, f)
print(f"wrote {len(cases)} cases, scipy {scipy.__version__}, numpy {np.__version__}")
