#!/usr/bin/env python3
"""Write scipy_golden.json: reference designs and responses for kestrel-signal.

Made with: python 3.11, numpy 2.4.6, scipy 1.17.1 (`pip install scipy==1.17.1`).
Regenerate: `python3 crates/kestrel-signal/tests/golden/generate.py` from the
repository root. The tests in ../golden.rs read the JSON; nothing else does.
"""
import json
import os

import numpy as np
import scipy
from scipy import signal

FS = 100.0
out = {"scipy_version": scipy.__version__, "numpy_version": np.__version__, "fs": FS}

iir = []
for order in range(1, 9):
    for cutoff in (1.0, 5.0, 10.0, 25.0, 40.0):
        for btype in ("lowpass", "highpass"):
            sos = signal.butter(order, cutoff, btype, output="sos", fs=FS)
            iir.append({"family": "butter", "order": order, "band": btype, "cutoff": [cutoff], "sos": sos.tolist()})
for order in range(1, 5):
    for btype in ("bandpass", "bandstop"):
        sos = signal.butter(order, [5.0, 20.0], btype, output="sos", fs=FS)
        iir.append({"family": "butter", "order": order, "band": btype, "cutoff": [5.0, 20.0], "sos": sos.tolist()})
for order in range(1, 9):
    for rp in (0.5, 1.0, 3.0):
        for btype in ("lowpass", "highpass"):
            sos = signal.cheby1(order, rp, 10.0, btype, output="sos", fs=FS)
            iir.append({"family": "cheby1", "ripple": rp, "order": order, "band": btype, "cutoff": [10.0], "sos": sos.tolist()})
for order in range(1, 11):
    for cutoff in (5.0, 10.0, 30.0):
        for btype in ("lowpass", "highpass"):
            sos = signal.bessel(order, cutoff, btype, output="sos", norm="phase", fs=FS)
            iir.append({"family": "bessel", "order": order, "band": btype, "cutoff": [cutoff], "sos": sos.tolist()})
out["iir"] = iir

fir = []
windows = {"rect": "boxcar", "hann": "hann", "hamming": "hamming", "blackman": "blackman", "kaiser8.6": ("kaiser", 8.6)}
for name, win in windows.items():
    for numtaps in (1, 5, 16, 31, 64, 101):
        taps = signal.firwin(numtaps, 10.0, window=win, pass_zero=True, fs=FS)
        fir.append({"window": name, "numtaps": numtaps, "band": "lowpass", "cutoff": [10.0], "taps": taps.tolist()})
    for numtaps in (5, 31, 101):
        taps = signal.firwin(numtaps, 20.0, window=win, pass_zero=False, fs=FS)
        fir.append({"window": name, "numtaps": numtaps, "band": "highpass", "cutoff": [20.0], "taps": taps.tolist()})
        taps = signal.firwin(numtaps, [5.0, 20.0], window=win, pass_zero=False, fs=FS)
        fir.append({"window": name, "numtaps": numtaps, "band": "bandpass", "cutoff": [5.0, 20.0], "taps": taps.tolist()})
out["fir"] = fir
out["kaiser_beta"] = [[a, signal.kaiser_beta(a)] for a in (10.0, 21.0, 30.0, 50.0, 60.0, 100.0)]

freqs = [0.0, 0.5, 1.0, 5.0, 10.0, 12.5, 20.0, 31.0, 45.0, 49.9]
resp = []
for spec, sos in (
    ("butter:4:10", signal.butter(4, 10.0, output="sos", fs=FS)),
    ("cheby1:5:1:10", signal.cheby1(5, 1.0, 10.0, output="sos", fs=FS)),
    ("bessel:6:15", signal.bessel(6, 15.0, output="sos", norm="phase", fs=FS)),
):
    _, h = signal.sosfreqz(sos, worN=freqs, fs=FS)
    b, a = signal.sos2tf(sos)
    _, gd = signal.group_delay((b, a), w=freqs, fs=FS)
    resp.append({"spec": spec, "freqs": freqs, "re": h.real.tolist(), "im": h.imag.tolist(), "group_delay": gd.tolist()})
for spec, taps in (("fir:31:10:hamming", signal.firwin(31, 10.0, fs=FS)),):
    _, h = signal.freqz(taps, worN=freqs, fs=FS)
    _, gd = signal.group_delay((taps, [1.0]), w=freqs, fs=FS)
    resp.append({"spec": spec, "freqs": freqs, "re": h.real.tolist(), "im": h.imag.tolist(), "group_delay": gd.tolist()})
out["responses"] = resp

rng = np.random.default_rng(12345)
t = np.arange(500) / FS
x = 9.81 + np.sin(2 * np.pi * 1.0 * t) + 0.3 * np.sin(2 * np.pi * 31.0 * t) + 0.05 * rng.standard_normal(t.size)
sos = signal.butter(4, 10.0, output="sos", fs=FS)
out["sosfiltfilt"] = {"spec": "butter:4:10", "x": x.tolist(), "y": signal.sosfiltfilt(sos, x).tolist()}
out["sosfilt_settled"] = {
    "spec": "butter:4:10",
    "y": signal.sosfilt(sos, x, zi=signal.sosfilt_zi(sos) * x[0])[0].tolist(),
}

here = os.path.dirname(os.path.abspath(__file__))
with open(os.path.join(here, "scipy_golden.json"), "w") as f:
    json.dump(out, f)
print(f"wrote {len(iir)} IIR, {len(fir)} FIR designs, {len(resp)} responses")
