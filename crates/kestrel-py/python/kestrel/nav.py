"""GPS/INS navigation: the batch run of ``kestrel run`` on files or arrays,
and the readers of the supported formats (kestrel CSV, named-column CSV,
the raw logger csv + ``.tag``, RTKLIB ``.pos``, KF-GINS) into arrays.

>>> sol = run("data/drive_0708/imu_1934.csv", "data/drive_0708/gnss_1934_sf.pos",
...           setup="data/drive_0708/setup.toml", gnss_interval=3, gnss_noise=2)
>>> sol["lat_deg"], sol["summary"]["rms_m"]
"""

import os as _os

from . import _kestrel as _k

__all__ = ["run", "read_imu", "read_gnss", "COLUMNS", "to_csv"]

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
    RMS / max errors against the file's RTK-fixed epochs). The GIL is
    released during the run.
    """
    return _k.run(_input(imu), _input(gnss), _path(setup), prefilter=prefilter,
                  gnss_interval=gnss_interval, gnss_noise=gnss_noise, seed=int(seed),
                  smooth=bool(smooth), model=model, gate=None if gate is None else str(gate),
                  constraints=constraints)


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
