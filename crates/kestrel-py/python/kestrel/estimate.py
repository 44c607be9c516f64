"""Estimation: :class:`KalmanFilter`, a run-time-sized linear Kalman filter
with filterpy's attribute names and calls, so that filterpy code runs with
one import changed::

    from kestrel.estimate import KalmanFilter   # was: from filterpy.kalman import KalmanFilter

    kf = KalmanFilter(dim_x=2, dim_z=1)
    kf.x = np.array([[0.0], [1.0]])
    kf.F = np.array([[1.0, 1.0], [0.0, 1.0]])
    kf.H = np.array([[1.0, 0.0]])
    kf.P *= 1000.0
    kf.R = 5.0
    kf.predict(); kf.update(1.2)

The matrices live in Rust: reading an attribute returns a numpy copy and
assigning copies in (``kf.P *= 1000`` works as in filterpy, an element edit
``kf.x[0] = 1`` on the returned copy does not reach the filter: assign the
whole array). ``predict()`` / ``update(z)`` allocate no numpy arrays.

Kestrel's additions: ``kf.nis`` (the NIS of the last update), ``gate=``
(constructor or attribute: a chi-square probability such as 0.999; a
measurement whose NIS exceeds the quantile is rejected and leaves the state
unchanged), ``update(z)`` returns whether it was applied and
``kf.accepted`` records it; ``backend=`` (``"nalgebra"``). A covariance
``S`` that is not positive definite raises :class:`kestrel.KestrelError`
and leaves the filter unchanged.
"""

from ._kestrel import KalmanFilter

__all__ = ["KalmanFilter"]
