"""Signal prefilters: designs in scipy's layout, streaming filtering over
``(n, channels)`` blocks, frequency response, zero-phase filtering, Welch
and Allan.

A prefilter is one textual spec everywhere: ``none``, ``ma:LEN``,
``ema:CUTOFF_HZ``, ``fir:TAPS:CUTOFF_HZ[:WINDOW]``, ``butter:ORDER:CUTOFF_HZ``,
``cheby1:ORDER:RIPPLE_DB:CUTOFF_HZ``, ``bessel:ORDER:CUTOFF_HZ``.
"""

import numpy as _np

from . import _kestrel as _k

__all__ = [
    "design",
    "coefficients",
    "Prefilter",
    "response",
    "filtfilt",
    "welch",
    "allan",
    "normalize_spec",
    "delay_ms",
    "SPEC_GRAMMAR",
]

SPEC_GRAMMAR = _k.spec_grammar()


def _f64(x):
    return _np.ascontiguousarray(x, dtype=_np.float64)


def design(family, order=None, cutoff=None, fs=None, band="lowpass", ripple=None,
           taps=None, window="hamming"):
    """Design a filter with scipy.signal's algorithms.

    ``family``: ``butter``, ``cheby1`` (needs ``ripple`` in dB) or ``bessel``
    (phase-normalised) return second-order sections, an ``(n_sections, 6)``
    array in scipy's ``output='sos'`` layout; ``fir`` (window method,
    ``taps`` taps, ``window`` as in the spec: hamming, hann, blackman, rect,
    kaiserBETA) and ``ma`` (moving average of ``taps`` samples) return the
    taps. ``cutoff`` in Hz (a pair for ``bandpass`` / ``bandstop``), ``fs``
    the sample rate in Hz. A spec such as ``"butter:4:10"`` as ``family``
    designs that spec at ``fs``.

    >>> sos = design("butter", order=4, cutoff=10.0, fs=100.0)
    >>> sos.shape
    (2, 6)
    """
    if fs is None:
        raise _k.KestrelError("design needs fs= (the sample rate in Hz)")
    if ":" in str(family) or str(family).strip().lower() in ("none", "ema"):
        c = _k.spec_coefficients(str(family), float(fs))
        if c is None:
            raise _k.KestrelError(
                f"spec '{family}' has no sections or taps (none and ema are not designs)")
        return c
    if cutoff is not None:
        cutoff = [float(c) for c in _np.atleast_1d(cutoff)]
    return _k.design(str(family), fs=float(fs), order=order, cutoff=cutoff, band=band,
                     ripple=ripple, taps=taps, window=window)


def coefficients(spec, fs):
    """The sections (``(n, 6)``) or taps of a prefilter spec at ``fs``;
    None for ``none`` and ``ema``."""
    return _k.spec_coefficients(str(spec), float(fs))


def normalize_spec(spec):
    """A spec in canonical form (``"BUTTER:2:10.0"`` -> ``"butter:2:10"``)."""
    return _k.normalize_spec(str(spec))


def delay_ms(spec, fs):
    """Group delay of a spec at its cutoff (1 Hz for ``none``/``ma``), ms."""
    return _k.delay_ms(str(spec), float(fs))


class Prefilter:
    """A streaming prefilter: one spec at ``fs`` Hz over ``channels`` channels.

    ``process(block)`` filters an ``(n, channels)`` block (``(n,)`` with one
    channel) and returns a new array of the same shape; the state carries
    over to the next block, so a record split into blocks gives the same
    output as the whole. IIR specs on up to 8 channels run as one bank
    (channels in lockstep, SIMD across them); the GIL is released while
    filtering. ``settle(x0)`` starts from the steady state of a constant
    input (like scipy's ``sosfilt_zi`` times ``x0``), ``reset()`` from zero.

    >>> pf = Prefilter("butter:4:10", fs=100.0, channels=6)
    >>> y = pf.process(np.zeros((1000, 6)))
    """

    __slots__ = ("_f",)

    def __init__(self, spec, fs, channels=1):
        self._f = _k.Prefilter(str(spec), float(fs), int(channels))

    def process(self, block):
        """Filter a block; see the class docstring."""
        b = block if (isinstance(block, _np.ndarray) and block.dtype == _np.float64
                      and block.flags.c_contiguous) else _f64(block)
        return self._f.process(b)

    def reset(self):
        """Return every channel to the zero state."""
        self._f.reset()

    def settle(self, x0):
        """Steady state for a constant input: a scalar, or one value per channel."""
        if _np.ndim(x0) == 0:
            self._f.settle(float(x0))
        else:
            self._f.settle(_f64(x0).ravel())

    @property
    def spec(self):
        """The spec in canonical form."""
        return self._f.spec

    @property
    def fs(self):
        """Sample rate (Hz)."""
        return self._f.fs

    @property
    def channels(self):
        """Number of channels."""
        return self._f.channels

    @property
    def engine(self):
        """``"bank"`` (IIR over the channels in lockstep) or ``"per-channel"``."""
        return self._f.engine

    def coefficients(self):
        """The design's sections or taps (None for ``none``/``ema``)."""
        return coefficients(self.spec, self.fs)

    def response(self, freqs):
        """Frequency response at ``freqs`` (Hz); see :func:`response`."""
        return response(self.spec, self.fs, freqs)

    def __repr__(self):
        return repr(self._f)


def response(spec, fs, freqs):
    """Frequency response of ``spec`` at ``fs`` at ``freqs`` (Hz, 0 to fs/2).

    Returns a dict of arrays: ``f``, ``h`` (complex), ``mag``, ``mag_db``,
    ``phase_rad``, ``group_delay_samples``, ``group_delay_s`` (the columns of
    ``kestrel response --json``).
    """
    return _k.response(str(spec), float(fs), _f64(_np.atleast_1d(freqs)))


def filtfilt(spec, fs, x, padlen=None):
    """Zero-phase filtering along axis 0 of ``x`` (``(n,)`` or
    ``(n, channels)``): scipy's ``sosfiltfilt`` (IIR specs) or ``filtfilt``
    (FIR) with ``padtype='odd'`` and scipy's default ``padlen`` unless given."""
    return _k.filtfilt(str(spec), float(fs), _f64(x), padlen)


def welch(x, fs, nperseg=256):
    """Welch PSD with a periodic Hann window and 50 % overlap, the mean of
    each segment removed: ``(f, Pxx)`` as ``scipy.signal.welch(x, fs,
    nperseg=nperseg)``."""
    return _k.welch(_f64(x).ravel(), float(fs), int(nperseg))


def allan(rate, tau0):
    """Overlapping Allan deviation of rate samples at period ``tau0`` (s),
    cluster sizes 1, 2, 4, ... up to N/4: ``(tau, adev)``."""
    return _k.allan(_f64(rate).ravel(), float(tau0))
