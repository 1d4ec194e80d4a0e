"""SR-UKF, UKF and EKF against an exact Kalman filter, against each other and against FilterPy."""

import numpy as np
import pytest

from controllers.filters import (
    ExtendedKalmanFilter,
    SquareRootUKF,
    UnscentedKalmanFilter,
    psd_factor,
    scaled_weights,
    sigma_points,
    tria,
)

FILTERS = (SquareRootUKF, UnscentedKalmanFilter, ExtendedKalmanFilter)


# -- linear-Gaussian model and the exact Kalman filter ------------------------------------------
def _spd(rng, n, scale):
    A = rng.normal(size=(n, n))
    return scale * (A @ A.T / n + 0.1 * np.eye(n))


@pytest.fixture
def linear_model():
    rng = np.random.default_rng(7)
    n, m, p = 4, 2, 1
    F = np.eye(n) + 0.1 * rng.normal(size=(n, n))
    # Stable, so the state stays O(1): sigma-point deviations are differences of absolute points
    # and lose digits in proportion to |x| / sqrt(P), which an exploding state would inflate.
    F *= 0.97 / np.abs(np.linalg.eigvals(F)).max()
    B = rng.normal(size=(n, p))
    H = rng.normal(size=(m, n))
    return dict(
        F=F,
        B=B,
        H=H,
        Q=_spd(rng, n, 1e-2),
        R=_spd(rng, m, 1e-1),
        x0=rng.normal(size=n),
        P0=_spd(rng, n, 1.0),
        fx=lambda X, u: X @ F.T + u @ B.T,
        hx=lambda X: X @ H.T,
        rng=rng,
    )


def _exact_kalman(model, inputs, measurements):
    """Textbook Kalman filter: x⁻ = Fx + Bu, P⁻ = FPFᵀ + Q, K = P⁻Hᵀ(HP⁻Hᵀ + R)⁻¹."""
    F, B, Q, R = model["F"], model["B"], model["Q"], model["R"]
    x, P = model["x0"].copy(), model["P0"].copy()
    history = []
    for u, z in zip(inputs, measurements, strict=True):
        x = F @ x + B @ u
        P = F @ P @ F.T + Q
        keep = ~np.isnan(z)
        H = model["H"][keep]
        S = H @ P @ H.T + R[np.ix_(keep, keep)]
        K = np.linalg.solve(S, H @ P).T
        x = x + K @ (z[keep] - H @ x)
        P = P - K @ S @ K.T
        history.append((x, P))
    return history


def _simulate(model, steps):
    rng = model["rng"]
    x = model["x0"] + rng.multivariate_normal(np.zeros(4), model["P0"])
    inputs, measurements = [], []
    for k in range(steps):
        u = np.array([np.sin(0.05 * k)])
        x = model["fx"](x, u) + rng.multivariate_normal(np.zeros(4), model["Q"])
        inputs.append(u)
        measurements.append(model["hx"](x) + rng.multivariate_normal(np.zeros(2), model["R"]))
    return inputs, measurements


def _run(filt, inputs, measurements):
    history = []
    for u, z in zip(inputs, measurements, strict=True):
        filt.predict(u)
        filt.update(z)
        history.append((filt.x.copy(), filt.P.copy()))
    return history


def _assert_histories_close(history, reference, rtol):
    for (x, P), (x_ref, P_ref) in zip(history, reference, strict=True):
        np.testing.assert_allclose(x, x_ref, rtol=rtol, atol=rtol * np.abs(x_ref).max())
        np.testing.assert_allclose(P, P_ref, rtol=rtol, atol=rtol * np.abs(P_ref).max())


@pytest.mark.parametrize("filter_class", FILTERS)
def test_linear_gaussian_equals_exact_kalman(linear_model, filter_class):
    inputs, measurements = _simulate(linear_model, 400)
    reference = _exact_kalman(linear_model, inputs, measurements)
    m = linear_model
    filt = filter_class(m["fx"], m["hx"], m["Q"], m["R"], m["x0"], m["P0"])
    _assert_histories_close(_run(filt, inputs, measurements), reference, 1e-10)
    assert filt.stats.fallbacks == 0 and filt.stats.updates == 400


def test_ekf_analytic_jacobians_equal_exact_kalman(linear_model):
    m = linear_model
    inputs, measurements = _simulate(m, 200)
    jacobians = (lambda x, u: m["F"], lambda x: m["H"])
    filt = ExtendedKalmanFilter(
        m["fx"], m["hx"], m["Q"], m["R"], m["x0"], m["P0"], jacobians=jacobians
    )
    reference = _exact_kalman(m, inputs, measurements)
    _assert_histories_close(_run(filt, inputs, measurements), reference, 1e-10)


@pytest.mark.parametrize("filter_class", FILTERS)
def test_missing_rows_skipped_like_kalman_on_remaining_rows(linear_model, filter_class):
    m = linear_model
    inputs, measurements = _simulate(m, 120)
    for k in range(0, 120, 3):
        measurements[k] = measurements[k].copy()
        measurements[k][k % 2] = np.nan
    reference = _exact_kalman(m, inputs, measurements)
    filt = filter_class(m["fx"], m["hx"], m["Q"], m["R"], m["x0"], m["P0"], missing="skip")
    _assert_histories_close(_run(filt, inputs, measurements), reference, 1e-10)
    assert filt.stats.skipped_rows == 40


def test_nan_measurement_rejected_by_default(linear_model):
    m = linear_model
    filt = SquareRootUKF(m["fx"], m["hx"], m["Q"], m["R"], m["x0"], m["P0"])
    filt.predict(np.zeros(1))
    x_before = filt.x.copy()
    with pytest.raises(ValueError, match="NaN.*missing='skip'"):
        filt.update(np.array([np.nan, 0.0]))
    np.testing.assert_array_equal(filt.x, x_before)


def test_all_rows_missing_leaves_the_prediction(linear_model):
    m = linear_model
    filt = SquareRootUKF(m["fx"], m["hx"], m["Q"], m["R"], m["x0"], m["P0"], missing="skip")
    filt.predict(np.zeros(1))
    x_before, P_before = filt.x.copy(), filt.P.copy()
    filt.update(np.array([np.nan, np.nan]))
    np.testing.assert_array_equal(filt.x, x_before)
    np.testing.assert_array_equal(filt.P, P_before)
    assert filt.stats.updates == 0 and filt.stats.skipped_rows == 2 and np.isnan(filt.nis)


# -- nonlinear model ------------------------------------------------------------------------------
def _pendulum_cart(X, u):
    """A 4-state nonlinear map; works on (n,) and (k, n), real or complex."""
    X = np.asarray(X)
    out = np.empty_like(X)
    out[..., 0] = X[..., 0] + 0.1 * X[..., 1]
    out[..., 1] = X[..., 1] - 0.1 * np.sin(X[..., 0]) + 0.05 * X[..., 2] * X[..., 3]
    out[..., 2] = 0.95 * X[..., 2] + 0.1 * np.cos(X[..., 3])
    out[..., 3] = X[..., 3] + 0.1 * X[..., 2]
    return out


def _range_bearing(X):
    X = np.asarray(X)
    distance = np.sqrt(1.0 + X[..., 0] ** 2 + X[..., 2] ** 2)
    return np.stack([distance, np.arctan2(X[..., 1], 2.0 + X[..., 3])], axis=-1)


NONLINEAR = dict(
    fx=_pendulum_cart,
    hx=_range_bearing,
    Q=np.diag([1e-3, 2e-3, 1e-3, 5e-4]),
    R=np.array([[1e-2, 2e-3], [2e-3, 1e-3]]),
    x0=np.array([0.5, 0.0, 0.2, 0.1]),
    P0=np.diag([0.1, 0.2, 0.1, 0.05]),
)


def _nonlinear_data(steps, seed=3):
    rng = np.random.default_rng(seed)
    m = NONLINEAR
    x = m["x0"] + rng.multivariate_normal(np.zeros(4), m["P0"])
    measurements = []
    for _ in range(steps):
        x = m["fx"](x, None) + rng.multivariate_normal(np.zeros(4), m["Q"])
        measurements.append(m["hx"](x) + rng.multivariate_normal(np.zeros(2), m["R"]))
    return [None] * steps, measurements


def _make(filter_class, **kwargs):
    m = NONLINEAR
    return filter_class(m["fx"], m["hx"], m["Q"], m["R"], m["x0"], m["P0"], **kwargs)


@pytest.mark.parametrize(
    "params", [dict(), dict(alpha=0.3), dict(alpha=0.8, kappa=1.0), dict(alpha=1.0, beta=0.0)]
)
def test_square_root_equals_plain_ukf_nonlinear(params):
    inputs, measurements = _nonlinear_data(300)
    sr = _make(SquareRootUKF, **params)
    ukf = _make(UnscentedKalmanFilter, **params)
    _assert_histories_close(_run(sr, inputs, measurements), _run(ukf, inputs, measurements), 1e-10)
    assert sr.stats.fallbacks == 0 and ukf.stats.fallbacks == 0
    assert sr.nis == pytest.approx(ukf.nis, rel=1e-10)
    np.testing.assert_allclose(sr.innovation, ukf.innovation, rtol=1e-10, atol=1e-13)
    np.testing.assert_allclose(sr.innovation_cov, ukf.innovation_cov, rtol=1e-10)


def test_square_root_factor_is_lower_triangular_cholesky():
    inputs, measurements = _nonlinear_data(20)
    sr = _make(SquareRootUKF)
    _run(sr, inputs, measurements)
    np.testing.assert_array_equal(sr.S, np.tril(sr.S))
    assert np.all(np.diagonal(sr.S) > 0)
    np.testing.assert_allclose(sr.S, np.linalg.cholesky(sr.P), rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize(
    "params", [dict(alpha=1.0, beta=2.0, kappa=0.0), dict(alpha=0.5, kappa=1.0)]
)
def test_square_root_equals_filterpy(params):
    filterpy = pytest.importorskip("filterpy.kalman")
    m = NONLINEAR
    inputs, measurements = _nonlinear_data(300)
    points = filterpy.MerweScaledSigmaPoints(
        4, params["alpha"], params.get("beta", 2.0), params["kappa"]
    )
    reference = filterpy.UnscentedKalmanFilter(
        4, 2, 0.1, hx=m["hx"], fx=lambda x, dt: m["fx"](x, None), points=points
    )
    reference.x, reference.P, reference.Q, reference.R = (
        m["x0"].copy(),
        m["P0"].copy(),
        m["Q"],
        m["R"],
    )
    history = []
    for z in measurements:
        reference.predict()
        reference.update(z)
        history.append((reference.x.copy(), reference.P.copy()))
    sr = _make(SquareRootUKF, **params)
    _assert_histories_close(_run(sr, inputs, measurements), history, 1e-9)
    assert sr.nis == pytest.approx(reference.mahalanobis**2, rel=1e-9)


def _wrap(angle):
    return (angle + np.pi) % (2.0 * np.pi) - np.pi


def test_angle_residuals_match_filterpy_across_the_branch_cut():
    """Bearing-only tracking of a target circling the sensor: the bearing crosses ±π."""
    filterpy = pytest.importorskip("filterpy.kalman")

    def fx(X, u):
        X = np.asarray(X)
        c, s = np.cos(0.005), np.sin(0.005)
        return np.stack([c * X[..., 0] - s * X[..., 1], s * X[..., 0] + c * X[..., 1]], axis=-1)

    def hx(X):
        X = np.asarray(X)
        return np.stack([np.arctan2(X[..., 1], X[..., 0]), np.hypot(X[..., 0], X[..., 1])], -1)

    def z_mean(Y, w):
        return np.array([np.arctan2(w @ np.sin(Y[:, 0]), w @ np.cos(Y[:, 0])), w @ Y[:, 1]])

    def residual_z(a, b):
        d = np.subtract(a, b)
        d[..., 0] = _wrap(d[..., 0])
        return d

    # The target creeps along the branch cut, so bearings and sigma points straddle ±π.
    Q, R = 1e-6 * np.eye(2), np.diag([0.03**2, 1e-2])
    x0, P0 = np.array([-3.0, -0.1]), 0.1 * np.eye(2)
    rng = np.random.default_rng(11)
    truth = 3.0 * np.array([np.cos(np.pi - 0.1), np.sin(np.pi - 0.1)])
    measurements = []
    for _ in range(60):
        truth = fx(truth, None)
        z = hx(truth) + rng.normal(size=2) * np.sqrt(np.diag(R))
        measurements.append(np.array([_wrap(z[0]), z[1]]))
    sr = SquareRootUKF(fx, hx, Q, R, x0, P0, residual_z=residual_z, z_mean_fn=z_mean)
    points = filterpy.MerweScaledSigmaPoints(2, 1.0, 2.0, 0.0)
    reference = filterpy.UnscentedKalmanFilter(
        2,
        2,
        1.0,
        hx=hx,
        fx=lambda x, dt: fx(x, None),
        points=points,
        z_mean_fn=z_mean,
        residual_z=residual_z,
    )
    reference.x, reference.P, reference.Q, reference.R = x0.copy(), P0.copy(), Q, R
    naive = SquareRootUKF(fx, hx, Q, R, x0, P0)
    crossings = 0
    for z in measurements:
        for f in (sr, reference, naive):
            f.predict()
            f.update(z)
        np.testing.assert_allclose(sr.x, reference.x, rtol=1e-9, atol=1e-12)
        crossings += z[0] < 0
    assert 10 < crossings < 50
    assert np.linalg.norm(sr.x - truth) < 0.1
    assert np.linalg.norm(naive.x - truth) > 10 * np.linalg.norm(sr.x - truth)


def test_ekf_numerical_jacobians_equal_analytic():
    def F(x, u):
        return np.array(
            [
                [1.0, 0.1, 0.0, 0.0],
                [-0.1 * np.cos(x[0]), 1.0, 0.05 * x[3], 0.05 * x[2]],
                [0.0, 0.0, 0.95, -0.1 * np.sin(x[3])],
                [0.0, 0.0, 0.1, 1.0],
            ]
        )

    def H(x):
        d = np.sqrt(1.0 + x[0] ** 2 + x[2] ** 2)
        q = (2.0 + x[3]) ** 2 + x[1] ** 2
        return np.array([[x[0] / d, 0.0, x[2] / d, 0.0], [0.0, (2.0 + x[3]) / q, 0.0, -x[1] / q]])

    inputs, measurements = _nonlinear_data(200)
    numerical = _make(ExtendedKalmanFilter)
    central = _make(ExtendedKalmanFilter, jacobian_method="central")
    analytic = _make(ExtendedKalmanFilter, jacobians=(F, H))
    reference = _run(analytic, inputs, measurements)
    # arctan2 rejects complex input, so "auto" differentiates hx by central differences.
    _assert_histories_close(_run(numerical, inputs, measurements), reference, 1e-6)
    _assert_histories_close(_run(central, inputs, measurements), reference, 1e-6)


def test_ekf_falls_back_to_central_differences_for_real_only_models():
    m = NONLINEAR

    def real_only(X, u):
        if np.iscomplexobj(X):
            raise TypeError("compiled model: real input only")
        return _pendulum_cart(X, u)

    ekf = ExtendedKalmanFilter(real_only, m["hx"], m["Q"], m["R"], m["x0"], m["P0"])
    reference = _make(ExtendedKalmanFilter)
    for f in (ekf, reference):
        f.predict()
    np.testing.assert_allclose(ekf.P, reference.P, rtol=1e-7)


# -- building blocks ------------------------------------------------------------------------------
def test_weights_match_closed_form_and_sign_threshold():
    for n in (1, 4, 13):
        for alpha in (1e-3, 0.3, 0.5176, 0.5177, 1.0):
            w = scaled_weights(n, alpha, 2.0, 0.0)
            assert w.mean.sum() == pytest.approx(1.0, abs=1e-9)
            assert w.cov[0] == pytest.approx(4.0 - alpha**2 - alpha**-2, rel=1e-9, abs=1e-9)
            assert (w.cov[0] >= 0) == (alpha >= np.sqrt(2.0 - np.sqrt(3.0)))
    w = scaled_weights(3)
    assert w.mean[0] == 0.0 and w.cov[0] == 2.0 and w.gamma == pytest.approx(np.sqrt(3.0))


def test_sigma_points_reproduce_mean_and_covariance():
    rng = np.random.default_rng(0)
    x, P = rng.normal(size=5), _spd(rng, 5, 2.0)
    for alpha, kappa in ((1.0, 0.0), (0.4, 2.0)):
        w = scaled_weights(5, alpha, 2.0, kappa)
        points = sigma_points(x, np.linalg.cholesky(P), w.gamma)
        np.testing.assert_allclose(w.mean @ points, x, rtol=1e-12)
        d = points - x
        np.testing.assert_allclose((w.cov[:, None] * d).T @ d, P, rtol=1e-12)


def test_tria_is_the_cholesky_factor_of_a_times_a_transposed():
    rng = np.random.default_rng(1)
    for k in (2, 5, 17):
        A = rng.normal(size=(5, k))
        S = tria(A)
        np.testing.assert_array_equal(S, np.tril(S))
        assert np.all(np.diagonal(S) >= 0)
        np.testing.assert_allclose(S @ S.T, A @ A.T, rtol=1e-12, atol=1e-12)
        if k >= 5:
            np.testing.assert_allclose(S, np.linalg.cholesky(A @ A.T), rtol=1e-10)


def test_psd_factor_accepts_singular_and_rejects_indefinite():
    singular = np.diag([1.0, 0.0, 4.0])
    L = psd_factor(singular, "Q")
    np.testing.assert_allclose(L @ L.T, singular, atol=1e-15)
    with pytest.raises(ValueError, match="Q must be positive semidefinite"):
        psd_factor(np.diag([1.0, -1e-3]), "Q")
    with pytest.raises(ValueError, match="R must be symmetric"):
        psd_factor(np.array([[1.0, 0.5], [0.0, 1.0]]), "R")


# -- bad input ------------------------------------------------------------------------------------
@pytest.mark.parametrize("filter_class", FILTERS)
@pytest.mark.parametrize(
    "change, name",
    [
        (dict(Q=np.eye(3)), "Q"),
        (dict(Q=np.diag([1.0, 1.0, -1.0, 1.0])), "Q"),
        (dict(R=np.array([[1.0, 0.2], [0.0, 1.0]])), "R"),
        (dict(R=np.diag([1.0, np.nan])), "R"),
        (dict(x0=np.zeros(3)), "Q"),
        (dict(x0=np.array([0.0, np.inf, 0.0, 0.0])), "x0"),
        (dict(P0=np.ones((4, 4)) - 2 * np.eye(4)), "P0"),
        (dict(fx="not callable"), "fx"),
    ],
)
def test_bad_arguments_raise_naming_them(filter_class, change, name):
    arguments = {k: NONLINEAR[k] for k in ("fx", "hx", "Q", "R", "x0", "P0")} | change
    with pytest.raises(ValueError, match=rf"^{name} "):
        filter_class(**arguments)


@pytest.mark.parametrize("filter_class", FILTERS)
def test_bad_measurements_and_models_raise(filter_class):
    filt = _make(filter_class)
    filt.predict()
    with pytest.raises(ValueError, match=r"z must have shape \(2,\)"):
        filt.update(np.zeros(3))
    with pytest.raises(ValueError, match="z must not contain infinite"):
        filt.update(np.array([np.inf, 0.0]))
    with pytest.raises(ValueError, match="^missing"):
        _make(filter_class, missing="ignore")
    with pytest.raises(ValueError, match="^x must have shape"):
        filt.x = np.zeros(2)
    with pytest.raises(ValueError, match="^P must be positive semidefinite"):
        filt.P = -np.eye(4)
    m = NONLINEAR
    wrong_shape = filter_class(lambda X, u: X[..., :2], m["hx"], m["Q"], m["R"], m["x0"], m["P0"])
    with pytest.raises(ValueError, match="^fx must map shape"):
        wrong_shape.predict()
    nan_model = filter_class(lambda X, u: X / 0.0, m["hx"], m["Q"], m["R"], m["x0"], m["P0"])
    with np.errstate(divide="ignore", invalid="ignore"), pytest.raises(ValueError, match="^fx"):
        nan_model.predict()


def test_setting_noise_and_covariance_revalidates():
    filt = _make(SquareRootUKF)
    filt.Q = 2.0 * NONLINEAR["Q"]
    np.testing.assert_allclose(filt.Q, 2.0 * NONLINEAR["Q"])
    filt.P = np.diag([1.0, 2.0, 3.0, 4.0])
    np.testing.assert_allclose(filt.S, np.diag(np.sqrt([1.0, 2.0, 3.0, 4.0])))
    with pytest.raises(ValueError, match=r"^R must have shape \(2, 2\)"):
        filt.R = np.eye(3)


def test_negative_centre_weight_downdate_and_its_counted_repair():
    from controllers.filters.srukf import _cholesky_downdate

    rng = np.random.default_rng(4)
    L = np.linalg.cholesky(_spd(rng, 4, 1.0))
    v = 0.3 * rng.normal(size=4)
    np.testing.assert_allclose(
        _cholesky_downdate(L, v), np.linalg.cholesky(L @ L.T - np.outer(v, v)), rtol=1e-12
    )
    assert _cholesky_downdate(L, 10.0 * L[:, 0]) is None

    sr = _make(SquareRootUKF, alpha=0.3)
    # A downdate that fails is repaired and counted, never silent.
    repaired = sr._downdate(L, 10.0 * L[:, 0])
    assert sr.stats.covariance_repairs == 1
    assert np.all(np.linalg.eigvalsh(repaired @ repaired.T) >= -1e-12)


@pytest.mark.parametrize("filter_class", FILTERS)
def test_singular_innovation_uses_pseudo_inverse_and_is_counted(filter_class):
    """A perfect sensor that sees nothing of the state: P_zz = 0, the gain must be zero."""
    m = NONLINEAR
    filt = filter_class(
        m["fx"], lambda X: 0.0 * X[..., :2], m["Q"], np.zeros((2, 2)), m["x0"], m["P0"]
    )
    filt.predict()
    x_prior, P_prior = filt.x.copy(), filt.P.copy()
    filt.update(np.zeros(2))
    assert filt.stats.singular_innovation == 1
    np.testing.assert_allclose(filt.x, x_prior, atol=1e-15)
    np.testing.assert_allclose(filt.P, P_prior, rtol=1e-12, atol=1e-15)
