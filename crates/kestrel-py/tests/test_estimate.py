"""kestrel.estimate.KalmanFilter against filterpy's KalmanFilter on the same
models, over many steps (1e-9)."""

import numpy as np
import pytest
from filterpy.common import Q_discrete_white_noise
from filterpy.kalman import KalmanFilter as FpKalmanFilter

import kestrel
from kestrel.estimate import KalmanFilter


def model(n, m, seed):
    """A stable random linear model with n states and m measurements."""
    rng = np.random.default_rng(seed)
    a = rng.standard_normal((n, n))
    f = np.eye(n) + 0.05 * a / np.sqrt(n)
    f *= 0.99 / np.max(np.abs(np.linalg.eigvals(f)))  # stable: the truth stays bounded
    q = 0.01 * (lambda b: b @ b.T)(rng.standard_normal((n, n))) / n + 1e-3 * np.eye(n)
    h = rng.standard_normal((m, n))
    r = 0.5 * np.eye(m) + 0.1 * (lambda b: b @ b.T)(rng.standard_normal((m, m))) / m
    return f, q, h, r


def setup(kf, f, q, h, r, n):
    kf.x = np.zeros((n, 1))
    kf.F = f
    kf.Q = q
    kf.H = h
    kf.R = r
    kf.P *= 10.0


@pytest.mark.parametrize("backend", ["auto", "faer", "nalgebra"])
@pytest.mark.parametrize("n,m", [(2, 1), (6, 3), (18, 6), (18, 1), (40, 10)])
def test_equals_filterpy(n, m, backend):
    f, q, h, r = model(n, m, seed=n)
    a = KalmanFilter(dim_x=n, dim_z=m, backend=backend)
    b = FpKalmanFilter(dim_x=n, dim_z=m)
    assert a.backend == backend
    setup(a, f, q, h, r, n)
    setup(b, f, q, h, r, n)
    rng = np.random.default_rng(100 + n)
    truth = rng.standard_normal((n, 1))
    for k in range(300):
        truth = f @ truth + 0.1 * rng.standard_normal((n, 1))
        z = h @ truth + rng.standard_normal((m, 1)) * 0.7
        a.predict()
        b.predict()
        np.testing.assert_allclose(a.x, b.x, rtol=1e-9, atol=1e-9)
        assert a.update(z) is True
        b.update(z)
        scale = max(1.0, np.max(np.abs(b.P)))
        np.testing.assert_allclose(a.x, b.x, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(a.P, b.P, rtol=1e-9, atol=1e-9 * scale)
        np.testing.assert_allclose(a.K, b.K, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(a.y, b.y, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(a.S, b.S, rtol=1e-9, atol=1e-9)
        assert a.log_likelihood == pytest.approx(b.log_likelihood, rel=1e-9, abs=1e-9)
        assert a.mahalanobis == pytest.approx(b.mahalanobis, rel=1e-9, abs=1e-9)
        assert a.nis == pytest.approx((b.y.T @ b.SI @ b.y).item(), rel=1e-9, abs=1e-9)
    np.testing.assert_allclose(a.x_prior, b.x_prior, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(a.P_post, b.P_post, rtol=1e-9, atol=1e-9)


def test_filterpy_tutorial_code_runs_unchanged():
    """The filterpy documentation's example with only the import changed."""
    out = []
    for KF in (KalmanFilter, FpKalmanFilter):
        f = KF(dim_x=2, dim_z=1)
        f.x = np.array([[2.], [0.]])
        f.F = np.array([[1., 1.], [0., 1.]])
        f.H = np.array([[1., 0.]])
        f.P *= 1000.
        f.R = 5
        f.Q = Q_discrete_white_noise(dim=2, dt=0.1, var=0.13)
        xs = []
        for z in np.linspace(0, 10, 50) + np.sin(np.arange(50)):
            f.predict()
            f.update(z)
            xs.append(f.x.copy())
        out.append(np.array(xs))
    np.testing.assert_allclose(out[0], out[1], rtol=1e-9, atol=1e-9)


def test_control_input_and_overrides():
    rng = np.random.default_rng(4)
    a, b = KalmanFilter(3, 2, dim_u=1), FpKalmanFilter(3, 2, dim_u=1)
    f, q, h, r = model(3, 2, seed=4)
    for kf in (a, b):
        setup(kf, f, q, h, r, 3)
        kf.B = np.array([[0.5], [1.0], [0.0]])
    for _ in range(50):
        u = rng.standard_normal((1, 1))
        z = rng.standard_normal((2, 1))
        a.predict(u=u)
        b.predict(u=u)
        a.update(z, R=2.0)
        b.update(z, R=2.0)
        np.testing.assert_allclose(a.x, b.x, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(a.P, b.P, rtol=1e-9, atol=1e-9)
    a.update(None)
    assert a.accepted is False and a.z is None


@pytest.mark.parametrize("n", [2, 6])
def test_gate_rejects_outliers_and_keeps_state(n):
    kf = KalmanFilter(n, 1, gate=0.999)
    if n == 6:  # the fixed-size path; a constant-velocity pair and four idle states
        kf.F = np.eye(6)
        f = np.eye(6)
        f[0, 1] = 1.0
        kf.F = f
        kf.H = np.eye(1, 6)
        kf.R = 1.0
        kf.predict()
        assert kf.update(0.5) is True
        kf.predict()
        x_prior, p_prior = kf.x, kf.P
        assert kf.update(1e3) is False and not kf.accepted
        np.testing.assert_array_equal(kf.x, x_prior)
        np.testing.assert_array_equal(kf.P, p_prior)
        return
    kf.F = np.array([[1., 1.], [0., 1.]])
    kf.H = np.array([[1., 0.]])
    kf.R = 1.0
    kf.predict()
    assert kf.update(0.5) is True and kf.accepted
    x, p = kf.x, kf.P
    kf.predict()
    x_prior, p_prior = kf.x, kf.P
    assert kf.update(1e3) is False
    assert kf.accepted is False
    assert kf.nis > kf.gate_threshold
    np.testing.assert_array_equal(kf.x, x_prior)
    np.testing.assert_array_equal(kf.P, p_prior)
    assert kf.gate_threshold == pytest.approx(10.827566170662733, rel=1e-9)
    assert not np.array_equal(x, x_prior) or not np.array_equal(p, p_prior)


@pytest.mark.parametrize("n", [2, 6])
def test_errors(n):
    kf = KalmanFilter(n, 1)
    with pytest.raises(kestrel.KestrelError, match=f"expected {n} x {n}"):
        kf.F = np.eye(n + 1)
    with pytest.raises(ValueError, match="not finite"):
        kf.update(np.nan)
    kf.R = -10.0  # S = H P H' + R < 0
    kf.H = np.eye(1, n)
    before = kf.x
    with pytest.raises(kestrel.KestrelError, match="not positive definite"):
        kf.update(1.0)
    np.testing.assert_array_equal(kf.x, before)
    with pytest.raises(kestrel.KestrelError):
        KalmanFilter(2, 1, backend="lapack")
