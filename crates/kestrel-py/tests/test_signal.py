"""kestrel.signal against scipy.signal: the golden families and orders of
crates/kestrel-signal/tests (compared through scipy itself), streaming,
response, filtfilt, welch and allan."""

import numpy as np
import pytest
from scipy import signal as ss

import kestrel
from kestrel import signal as ks

FS = 100.0
TOL = 1e-10


def close(a, b, tol=TOL):
    a, b = np.asarray(a), np.asarray(b)
    assert a.shape == b.shape, (a.shape, b.shape)
    assert np.all(np.abs(a - b) <= tol * np.maximum(np.abs(b), 1.0)), np.max(np.abs(a - b))


def iir_cases():
    for order in range(1, 9):
        for cutoff in (1.0, 5.0, 10.0, 25.0, 40.0):
            for band in ("lowpass", "highpass"):
                yield "butter", order, [cutoff], band, None
    for order in range(1, 5):
        for band in ("bandpass", "bandstop"):
            yield "butter", order, [5.0, 20.0], band, None
    for order in range(1, 9):
        for rp in (0.5, 1.0, 3.0):
            for band in ("lowpass", "highpass"):
                yield "cheby1", order, [10.0], band, rp
    for order in range(1, 11):
        for cutoff in (5.0, 10.0, 30.0):
            for band in ("lowpass", "highpass"):
                yield "bessel", order, [cutoff], band, None


@pytest.mark.parametrize("family,order,cutoff,band,rp", list(iir_cases()))
def test_iir_design_equals_scipy(family, order, cutoff, band, rp):
    wn = cutoff[0] if len(cutoff) == 1 else cutoff
    if family == "butter":
        ref = ss.butter(order, wn, band, output="sos", fs=FS)
    elif family == "cheby1":
        ref = ss.cheby1(order, rp, wn, band, output="sos", fs=FS)
    else:
        ref = ss.bessel(order, wn, band, output="sos", norm="phase", fs=FS)
    got = ks.design(family, order=order, cutoff=wn, fs=FS, band=band, ripple=rp)
    assert got.dtype == np.float64 and got.shape == ref.shape
    close(got, ref)


WINDOWS = {"rect": "boxcar", "hann": "hann", "hamming": "hamming", "blackman": "blackman",
           "kaiser8.6": ("kaiser", 8.6)}


@pytest.mark.parametrize("name", list(WINDOWS))
@pytest.mark.parametrize("numtaps", [1, 5, 16, 31, 64, 101])
def test_firwin_equals_scipy(name, numtaps):
    ref = ss.firwin(numtaps, 10.0, window=WINDOWS[name], pass_zero=True, fs=FS)
    close(ks.design("fir", taps=numtaps, cutoff=10.0, fs=FS, window=name), ref)
    if numtaps % 2 == 1 and numtaps > 1:
        close(ks.design("fir", taps=numtaps, cutoff=20.0, fs=FS, window=name, band="highpass"),
              ss.firwin(numtaps, 20.0, window=WINDOWS[name], pass_zero=False, fs=FS))
        close(ks.design("fir", taps=numtaps, cutoff=[5.0, 20.0], fs=FS, window=name,
                        band="bandpass"),
              ss.firwin(numtaps, [5.0, 20.0], window=WINDOWS[name], pass_zero=False, fs=FS))


def test_spec_designs():
    close(ks.design("butter:4:10", fs=FS), ss.butter(4, 10.0, output="sos", fs=FS))
    close(ks.design("cheby1:5:1:10", fs=FS), ss.cheby1(5, 1.0, 10.0, output="sos", fs=FS))
    close(ks.design("fir:31:10", fs=FS), ss.firwin(31, 10.0, fs=FS))
    close(ks.design("ma:5", fs=FS), np.full(5, 0.2))
    assert ks.coefficients("ema:5", FS) is None


@pytest.mark.parametrize("spec", ["butter:4:10", "cheby1:5:1:10", "bessel:6:15", "butter:8:5"])
@pytest.mark.parametrize("channels", [1, 3, 6, 9])
def test_prefilter_streaming_equals_sosfilt(spec, channels):
    rng = np.random.default_rng(7)
    x = rng.standard_normal((3001, channels))
    sos = ks.design(spec, fs=FS)
    ref = ss.sosfilt(sos, x, axis=0)
    pf = ks.Prefilter(spec, FS, channels)
    assert pf.engine == ("bank" if channels <= 8 else "per-channel")
    parts = [pf.process(x[a:b]) for a, b in ((0, 1), (1, 1000), (1000, 1000), (1000, 3001))]
    y = np.concatenate(parts)
    close(y, ref)
    pf.reset()
    close(pf.process(x), ref)


@pytest.mark.parametrize("spec", ["fir:31:10", "ma:5", "fir:16:20:kaiser8.6"])
def test_prefilter_fir_equals_lfilter(spec):
    rng = np.random.default_rng(3)
    x = rng.standard_normal((2000, 6))
    taps = ks.design(spec, fs=FS)
    pf = ks.Prefilter(spec, FS, 6)
    close(np.concatenate([pf.process(x[:777]), pf.process(x[777:])]),
          ss.lfilter(taps, [1.0], x, axis=0))


def test_prefilter_settle_equals_sosfilt_zi():
    rng = np.random.default_rng(12345)
    x = 9.81 + rng.standard_normal((500, 6))
    sos = ks.design("butter:4:10", fs=FS)
    zi = ss.sosfilt_zi(sos)
    ref = np.column_stack([ss.sosfilt(sos, x[:, c], zi=zi * x[0, c])[0] for c in range(6)])
    pf = ks.Prefilter("butter:4:10", FS, 6)
    pf.settle(x[0])
    close(pf.process(x), ref)


def test_prefilter_input_layouts():
    x = np.arange(600, dtype=np.float32).reshape(100, 6)
    pf = ks.Prefilter("butter:2:10", FS, 6)
    y = pf.process(x)  # float32 is converted
    pf2 = ks.Prefilter("butter:2:10", FS, 6)
    xf = np.asfortranarray(x.astype(np.float64))
    close(pf2.process(xf), y)
    one = ks.Prefilter("butter:2:10", FS)
    assert one.process(np.ones(10)).shape == (10,)


def test_errors_are_one_line_kestrel_errors():
    for bad in (lambda: ks.Prefilter("butter:x:10", FS, 6),
                lambda: ks.design("butter", order=4, cutoff=60.0, fs=FS),
                lambda: ks.Prefilter("butter:2:10", FS, 6).process(np.zeros((10, 5))),
                lambda: ks.Prefilter("butter:2:10", FS, 1).process(np.array([1.0, np.nan])),
                lambda: ks.welch(np.zeros(4), FS, 8)):
        with pytest.raises(kestrel.KestrelError) as e:
            bad()
        assert isinstance(e.value, ValueError)
        assert "\n" not in str(e.value)
    with pytest.raises(ValueError, match="bad prefilter spec 'butter:x:10'"):
        ks.Prefilter("butter:x:10", FS, 6)


@pytest.mark.parametrize("spec", ["butter:4:10", "cheby1:5:1:10", "bessel:6:15", "fir:31:10:hamming"])
def test_response_equals_scipy(spec):
    freqs = np.array([0.0, 0.5, 1.0, 5.0, 10.0, 12.5, 20.0, 31.0, 45.0, 49.9])
    r = ks.response(spec, FS, freqs)
    c = ks.design(spec, fs=FS)
    if c.ndim == 2:
        _, h = ss.sosfreqz(c, worN=freqs, fs=FS)
        b, a = ss.sos2tf(c)
    else:
        _, h = ss.freqz(c, worN=freqs, fs=FS)
        b, a = c, [1.0]
    close(r["h"].real, h.real)
    close(r["h"].imag, h.imag)
    _, gd = ss.group_delay((b, a), w=freqs, fs=FS)
    ok = np.abs(h) > 1e-2
    close(r["group_delay_samples"][ok], gd[ok], 1e-9)
    close(r["mag"], np.abs(h))


def test_filtfilt_equals_sosfiltfilt_and_filtfilt():
    rng = np.random.default_rng(12345)
    t = np.arange(500) / FS
    x = 9.81 + np.sin(2 * np.pi * t) + 0.3 * np.sin(2 * np.pi * 31 * t) + 0.05 * rng.standard_normal(500)
    close(ks.filtfilt("butter:4:10", FS, x), ss.sosfiltfilt(ks.design("butter:4:10", fs=FS), x))
    taps = ks.design("fir:31:10", fs=FS)
    close(ks.filtfilt("fir:31:10", FS, x), ss.filtfilt(taps, [1.0], x))
    x2 = np.column_stack([x, 2 * x])
    close(ks.filtfilt("butter:4:10", FS, x2),
          ss.sosfiltfilt(ks.design("butter:4:10", fs=FS), x2, axis=0))


def test_welch_equals_scipy():
    x = np.random.default_rng(5).standard_normal(10000)
    f, p = ks.welch(x, FS, nperseg=256)
    fr, pr = ss.welch(x, FS, nperseg=256)
    close(f, fr)
    close(p, pr)


def test_allan_white_noise_slope():
    rng = np.random.default_rng(9)
    tau, adev = ks.allan(rng.standard_normal(2 ** 16), 0.01)
    assert tau[0] == 0.01 and len(tau) == len(adev)
    slope = np.polyfit(np.log(tau[:8]), np.log(adev[:8]), 1)[0]
    assert -0.6 < slope < -0.4
