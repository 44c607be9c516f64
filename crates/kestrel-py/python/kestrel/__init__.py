"""Kestrel for numpy users.

Submodules:

- :mod:`kestrel.signal` -- scipy-compatible filter designs, the streaming
  multi-channel :class:`~kestrel.signal.Prefilter`, frequency response,
  zero-phase filtering, Welch PSD and Allan deviation.
- :mod:`kestrel.estimate` -- :class:`~kestrel.estimate.KalmanFilter`, a
  drop-in for ``filterpy.kalman.KalmanFilter`` with NIS and gating.
- :mod:`kestrel.nav` -- the GNSS/INS batch run of ``kestrel run`` on files
  or arrays, and the readers.
- :mod:`kestrel.sim` -- scenario simulation, seeded Monte Carlo runs and
  :func:`~kestrel.sim.study`, the ``kestrel compare`` table, locally or on a
  Dask cluster.

Every error from the Rust core is a :class:`KestrelError` (a ``ValueError``)
with the Rust error's one-line message.
"""

from ._kestrel import KestrelError, __version__
from . import signal, estimate, nav, sim

__all__ = ["KestrelError", "__version__", "signal", "estimate", "nav", "sim"]
