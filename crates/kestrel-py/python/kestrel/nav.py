"""GPS/INS navigation: the batch run of ``kestrel run`` on files or arrays,
and the readers of the supported formats (kestrel CSV, named-column CSV,
the raw logger csv + ``.tag``, RTKLIB ``.pos``, KF-GINS) into arrays.

>>> sol = run("data/drive_0708/imu_1934.csv", "data/drive_0708/gnss_1934_sf.pos",
...           setup="data/drive_0708/setup.toml", gnss_interval=3, gnss_noise=2)
>>> sol["lat_deg"], sol["summary"]["rms_m"]
"""

import os as _os

from . import _kestrel as _k

__all__ = ["run", "Navigator", "read_imu", "read_gnss", "COLUMNS", "to_csv"]

#: The solution.csv columns, in order (the keys of :func:`run`'s result).
COLUMNS = tuple(_k.solution_columns())


def _path(p):
    return None if p is None else _os.fspath(p)


def _input(x):
    return x if isinstance(x, dict) else _os.fspath(x)


def run(imu, gnss, setup=None, *, prefilter=None, gnss_interval=None, gnss_noise=None,
        seed=1, smooth=False, model=None, gate=None, constraints=None):
    """Integrate IMU and GNSS as ``kestrel run`` does.

    ``imu``, ``gnss``: file paths (read through the set-up, as the CLI) or
    dicts of arrays as :func:`read_imu` / :func:`read_gnss` return them.
    ``setup``: a set-up TOML file (None: the CLI's defaults without
    ``--setup``). The keyword options are the CLI's ``--prefilter``,
    ``--gnss-interval``, ``--gnss-noise``, ``--seed``, ``--smooth``,
    ``--model``, ``--gate`` and ``--constraints``.

    Returns a dict: one float64 array per solution.csv column (see
    :data:`COLUMNS`; full precision, the CSV rounds), ``"smoothed"`` (the
    same for the RTS-smoothed solution, with ``smooth=True``) and
    ``"summary"`` (counts, warnings, consistency and, with a set-up, the
    RMS / max errors against the file's RTK-fixed epochs; with a set-up,
    ``gnss`` a file path (arrays carry no fixed epochs) and ``gnss_noise``
    above 0, ``"at_gnss_epochs"``: the fixes' RMS and the forward
    solution's right after each update, at the fixes' epochs, as in
    summary.json, and an ``accuracy:`` warning where the solution is more
    than 10 % worse). The GIL is released during the run.
    """
    return _k.run(_input(imu), _input(gnss), _path(setup), prefilter=prefilter,
                  gnss_interval=gnss_interval, gnss_noise=gnss_noise, seed=int(seed),
                  smooth=bool(smooth), model=model, gate=None if gate is None else str(gate),
                  constraints=constraints)


class Navigator:
    """The streaming navigator: ``push_imu`` / ``push_gnss`` one at a time,
    or ``push(imu=..., gnss=...)`` blocks of arrays, in time order; take the
    solution with ``records()`` (the solution.csv columns). ``setup``: a
    set-up TOML (None: defaults); ``prefilter``, ``model``, ``gate`` as in
    :func:`run`. Pushing a whole recording and ``flush()`` gives the same
    records as :func:`run` on it (same set-up, no GNSS degradation)."""

    def __init__(self, setup=None, *, prefilter=None, model=None, gate=None):
        self._n = _k.Navigator(_path(setup), prefilter=prefilter, model=model,
                               gate=None if gate is None else str(gate))

    def push_imu(self, t, gyro, accel):
        """One IMU sample (s, rad/s, m/s^2, body right-forward-up); returns
        the number of new records."""
        return self._n.push_imu(float(t), [float(v) for v in gyro], [float(v) for v in accel])

    def push_gnss(self, t, lat, lon, h, sigma, vel=None, sigma_vel=None):
        """One GNSS fix (lat/lon in rad, sigma ENU in m)."""
        return self._n.push_gnss(float(t), float(lat), float(lon), float(h),
                                 [float(v) for v in sigma],
                                 None if vel is None else [float(v) for v in vel],
                                 None if sigma_vel is None else [float(v) for v in sigma_vel])

    def push(self, imu=None, gnss=None):
        """Blocks of arrays (dicts as :func:`read_imu` / :func:`read_gnss`
        return them), merged in time order; returns the number of new records."""
        return self._n.push(imu, gnss)

    def flush(self):
        """End of data."""
        return self._n.flush()

    def records(self, clear=False):
        """The records so far as a dict of solution.csv columns."""
        return self._n.records(clear)

    @property
    def events(self):
        """The events so far, one line each."""
        return self._n.events

    @property
    def status(self):
        """``"initialising"``, ``"heading unknown"`` or ``"navigating"``."""
        return self._n.status


def read_imu(path, setup=None):
    """Read an IMU file through a set-up (format, axes, units, time offset):
    ``{"t", "gyro" (n, 3) rad/s, "accel" (n, 3) m/s^2}`` in body
    right-forward-up on GNSS time, plus ``mean_rate_hz``, ``median_step_s``,
    ``warnings``."""
    return _k.read_imu(_os.fspath(path), _path(setup))


def read_gnss(path, setup=None):
    """Read a GNSS file through a set-up: ``{"t", "lat", "lon" (rad), "h",
    "sigma" (n, 3), "vel" (n, 3, NaN where absent), "sigma_vel"}``, plus
    ``fixed`` (the RTK-fixed epochs as such a dict, or None) and
    ``warnings``."""
    return _k.read_gnss(_os.fspath(path), _path(setup))


def to_csv(solution, path):
    """Write a :func:`run` result as CSV with the solution.csv header (full
    precision)."""
    import numpy as np

    cols = np.column_stack([solution[c] for c in COLUMNS])
    np.savetxt(path, cols, delimiter=",", header=",".join(COLUMNS), comments="", fmt="%.17g")
