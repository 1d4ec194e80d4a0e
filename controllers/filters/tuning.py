"""Process-noise tuning on training records: maximum likelihood of the innovations, NIS or NEES
matching.

A Kalman-type filter run over a record ``z_0, u_0, z_1, ..., u_{T-1}, z_T`` factorises the
likelihood of the measurements into its innovations ``ν_k`` with covariances ``S_k`` (the
prediction-error decomposition). :func:`tune_process_noise` scales blocks of a process-noise
covariance ``Q0`` and picks the scales that maximise that likelihood over a few training
records, or that bring the mean NIS per channel to 1, or, on simulated records that carry
the true state, the mean NEES per state to 1. See docs/filters.md for the maths.
"""

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import scipy.optimize

from controllers.filters.base import FilterDivergence, KalmanFilterBase

__all__ = [
    "CRITERIA",
    "InnovationSummary",
    "NoiseTuningResult",
    "TrainingRecord",
    "innovation_summary",
    "scaled_covariance",
    "tune_process_noise",
]

CRITERIA = ("likelihood", "nis", "nees")
_LOG_2PI = math.log(2.0 * math.pi)


@dataclass(frozen=True)
class TrainingRecord:
    """One record a filter is run over: ``measurements[0]`` updates the prior, then for every
    k >= 1 the filter predicts with ``inputs[k - 1]`` and updates with ``measurements[k]``.

    Attributes
    ----------
    inputs : sequence, length T
        Inputs passed to ``predict`` unchanged.
    measurements : ndarray, shape (T + 1, m)
        NaN entries are missing channels (the filter needs ``missing="skip"``); a row of NaN
        is no update.
    truth : ndarray, shape (T + 1, n), optional
        The true state at each measurement (a simulated record): the NEES criterion compares
        the estimate after each step with it.
    initial_estimate : ndarray, shape (n,), optional
        The filter's estimate before ``measurements[0]`` (default: the one it was built with),
        as a Monte Carlo test draws it from the prior for each record.
    """

    inputs: Sequence
    measurements: np.ndarray
    truth: np.ndarray | None = None
    initial_estimate: np.ndarray | None = None


@dataclass(frozen=True)
class InnovationSummary:
    """What the innovations of one or more filter runs say.

    Attributes
    ----------
    log_likelihood : float
        Σ_k −½ (log det S_k + ν_kᵀ S_k⁻¹ ν_k + m_k log 2π) over the updates.
    nis : float
        Σ_k ν_kᵀ S_k⁻¹ ν_k.
    channels : int
        Σ_k m_k, the measured channels over the updates (the NIS sum's expectation).
    updates : int
    nees : float
        Σ_k e_kᵀ P_k⁻¹ e_k over the steps, e_k the error of the states compared (0 without
        truth).
    nees_terms : int
        Steps times states compared (the NEES sum's expectation).
    """

    log_likelihood: float
    nis: float
    channels: int
    updates: int
    nees: float = 0.0
    nees_terms: int = 0

    @property
    def anis(self) -> float:
        """Mean NIS per channel: 1 for a consistent filter."""
        return self.nis / self.channels if self.channels else math.nan

    @property
    def anees(self) -> float:
        """Mean NEES per state compared: 1 for a consistent filter."""
        return self.nees / self.nees_terms if self.nees_terms else math.nan

    def __add__(self, other: "InnovationSummary") -> "InnovationSummary":
        return InnovationSummary(
            self.log_likelihood + other.log_likelihood,
            self.nis + other.nis,
            self.channels + other.channels,
            self.updates + other.updates,
            self.nees + other.nees,
            self.nees_terms + other.nees_terms,
        )


def innovation_summary(
    filt: KalmanFilterBase, record: TrainingRecord, nees_states: Sequence[int] | None = None
) -> InnovationSummary:
    """Run ``filt`` over ``record`` and sum its innovations' log-likelihood and NIS, and with
    ``nees_states`` the NEES of those states after every step (the record needs ``truth``).

    Raises what the filter raises (:class:`~controllers.filters.base.FilterDivergence`, a
    ValueError for bad input); :func:`tune_process_noise` counts a divergence as a failed
    evaluation.
    """
    log_likelihood, nis, channels, updates = 0.0, 0.0, 0, 0
    nees, nees_terms = 0.0, 0
    if nees_states is not None:
        if record.truth is None:
            raise ValueError("the NEES needs records with truth")
        states = np.asarray(nees_states, dtype=int)
        truth = np.asarray(record.truth, dtype=float)
        if truth.shape[0] != len(record.measurements):
            raise ValueError(
                f"truth must have one row per measurement ({len(record.measurements)}), "
                f"got {truth.shape[0]}"
            )
    if record.initial_estimate is not None:
        filt.x = record.initial_estimate
    for k, z in enumerate(np.asarray(record.measurements, dtype=float)):
        if k > 0:
            filt.predict(record.inputs[k - 1])
        if not np.isnan(z).all():
            step_log_likelihood, m = _update(filt, z, k)
            log_likelihood += step_log_likelihood
            nis += filt.nis
            channels += m
            updates += 1
        if nees_states is not None:
            error = (filt.x - truth[k])[states]
            nees += float(error @ np.linalg.solve(filt.P[np.ix_(states, states)], error))
            nees_terms += states.size
    return InnovationSummary(log_likelihood, nis, channels, updates, nees, nees_terms)


def _update(filt: KalmanFilterBase, z: np.ndarray, k: int) -> tuple[float, int]:
    """Update ``filt`` with ``z``; the innovation's log-likelihood and its channel count."""
    filt.update(z)
    m = filt.innovation.size
    sign, log_det = np.linalg.slogdet(filt.innovation_cov)
    if sign <= 0.0 or not math.isfinite(filt.nis):
        raise FilterDivergence(f"the innovation covariance is singular at update {k}")
    return -0.5 * (log_det + filt.nis + m * _LOG_2PI), m


def scaled_covariance(Q0: np.ndarray, groups: Sequence, log_scales: np.ndarray) -> np.ndarray:
    """``D Q0 D`` with ``D_ii = exp(θ_g / 2)`` for i in group g (1 outside every group): the
    variances of group g multiplied by ``exp(θ_g)``, correlations kept, positive
    semidefinite whenever Q0 is."""
    d = np.ones(Q0.shape[0])
    for indices, theta in zip(groups, log_scales, strict=True):
        d[np.asarray(indices)] = math.exp(0.5 * float(theta))
    return d[:, None] * Q0 * d[None, :]


@dataclass(frozen=True)
class NoiseTuningResult:
    """Outcome of :func:`tune_process_noise` (scipy-style).

    Attributes
    ----------
    Q : ndarray
        The tuned process-noise covariance ``scaled_covariance(Q0, groups, log_scales)``.
    log_scales : ndarray
        θ: the natural log of each group's variance scale.
    std_scales : ndarray
        ``exp(θ / 2)``: each group's standard-deviation multiplier.
    standard_errors : ndarray or None
        Standard errors of θ from the observed information (the inverse Hessian of the negative
        log-likelihood in θ, by central differences), with ``standard_errors=True`` and the
        likelihood criterion; None otherwise or when that Hessian is not positive definite
        (the message then says so).
    fun : float
        The objective at the optimum: the negative log-likelihood summed over the records, or
        the squared log of the mean NIS per channel or of the mean NEES per state.
    summary : InnovationSummary
        Innovations of every record at the optimum (log-likelihood, ANIS; ANEES with the
        NEES criterion).
    at_bound : ndarray of bool
        Groups whose θ ended within 1e-3 of a bound: the data asks for more (or less) noise
        than the bounds allow.
    success : bool
    status : int
        0 converged, 1 the optimiser's evaluation or iteration limit, 2 another failure of
        the optimiser, 3 every filter run at the optimum diverged.
    message : str
    nfev, nit : int
        Objective evaluations (each one run over every record) and optimiser iterations.
    failed_evaluations : int
        Evaluations in which a filter diverged; they score +inf, so the optimiser moves away.
    criterion : str
    """

    Q: np.ndarray
    log_scales: np.ndarray
    std_scales: np.ndarray
    standard_errors: np.ndarray | None
    fun: float
    summary: InnovationSummary
    at_bound: np.ndarray
    success: bool
    status: int
    message: str
    nfev: int
    nit: int
    failed_evaluations: int
    criterion: str


def tune_process_noise(
    make_filter: Callable[[np.ndarray], KalmanFilterBase],
    records: Sequence[TrainingRecord],
    Q0: np.ndarray,
    groups: Sequence,
    *,
    criterion: str = "likelihood",
    x0: Sequence[float] | None = None,
    bounds: tuple[float, float] = (-12.0, 12.0),
    method: str = "Nelder-Mead",
    options: dict | None = None,
    standard_errors: bool = False,
    nees_states: Sequence[int] | None = None,
) -> NoiseTuningResult:
    """Scale blocks of a process-noise covariance to fit training records.

    Parameters
    ----------
    make_filter : callable
        ``make_filter(Q) -> filter``: a fresh filter with process noise Q (every other setting,
        prior included, fixed). Called once per record and evaluation.
    records : sequence of TrainingRecord
        Training data, disjoint from any data the tuned filter is evaluated on.
    Q0 : array_like, shape (n, n)
        Process noise to scale (symmetric positive semidefinite).
    groups : sequence of index arrays
        One free scale per group: the variances of its states are multiplied by ``exp(θ_g)``.
        States outside every group keep Q0.
    criterion : {"likelihood", "nis", "nees"}
        "likelihood": minimise the negative log-likelihood of the innovations summed over the
        records (maximum likelihood; each group's scale is identified by how its noise shapes
        the innovation covariances over time). "nis": minimise ``log(ANIS)²``, ANIS the mean
        NIS per channel over the records; it is one equation, so it takes exactly one group
        (e.g. a common factor on a Q tuned by likelihood). "nees": minimise ``log(ANEES)²``,
        ANEES the mean NEES per state of ``nees_states`` over every step of the records,
        which must carry ``truth`` (simulations); one equation and one group, like "nis". It
        sees the states the innovations resolve slowly, where the likelihood is flat.
    x0 : sequence of float, optional
        Starting θ (default zeros: Q0 itself).
    bounds : (low, high)
        Bounds of every θ_g (default ±12: variance scales from 6e-6 to 1.6e5).
    method : str
        Method of :func:`scipy.optimize.minimize` that accepts bounds ("Nelder-Mead",
        "Powell", "L-BFGS-B", ...). Nelder-Mead needs no gradient and tolerates the +inf of a
        diverged run; its first simplex steps one unit of θ (a factor e on a variance) along
        each coordinate.
    options : dict, optional
        Passed to the optimiser; for Nelder-Mead the default is ``xatol=0.02`` (2 % on a
        variance), ``fatol=0.05`` (a likelihood-ratio change far below the 1.92 of a 95 %
        confidence interval) and ``maxfev=200 * len(groups)``.
    standard_errors : bool
        Also compute the standard errors of θ (2 g² + 1 more evaluations for g groups).
    nees_states : sequence of int, optional
        The states the NEES criterion compares (required by it, ignored otherwise).

    Returns
    -------
    NoiseTuningResult
    """
    if criterion not in CRITERIA:
        raise ValueError(f"criterion must be one of {CRITERIA}, got {criterion!r}")
    if not callable(make_filter):
        raise ValueError(f"make_filter must be callable, got {type(make_filter).__name__}")
    records = list(records)
    if not records:
        raise ValueError("records must hold at least one TrainingRecord")
    Q0 = np.asarray(Q0, dtype=float)
    if Q0.ndim != 2 or Q0.shape[0] != Q0.shape[1]:
        raise ValueError(f"Q0 must be a square matrix, got shape {Q0.shape}")
    groups = [np.atleast_1d(np.asarray(g, dtype=int)) for g in groups]
    if not groups:
        raise ValueError("groups must hold at least one index array")
    flat = np.concatenate(groups)
    if flat.min() < 0 or flat.max() >= Q0.shape[0] or np.unique(flat).size != flat.size:
        raise ValueError(
            f"groups must be disjoint indices in [0, {Q0.shape[0]}), "
            f"got {[g.tolist() for g in groups]}"
        )
    if criterion in ("nis", "nees") and len(groups) != 1:
        raise ValueError(
            f"the {criterion.upper()} criterion is one equation and fits one scale, got "
            f"{len(groups)} groups"
        )
    if criterion == "nees":
        if nees_states is None:
            raise ValueError("the NEES criterion needs nees_states")
        if any(record.truth is None for record in records):
            raise ValueError("the NEES criterion needs records with truth")
    else:
        nees_states = None
    low, high = (float(b) for b in bounds)
    if not low < high:
        raise ValueError(f"bounds must be (low, high) with low < high, got {bounds!r}")
    start = np.zeros(len(groups)) if x0 is None else np.asarray(x0, dtype=float)
    if start.shape != (len(groups),) or not np.all(np.isfinite(start)):
        raise ValueError(f"x0 must be {len(groups)} finite numbers, got {x0!r}")
    start = np.clip(start, low, high)

    failures = 0

    def summarise(theta) -> InnovationSummary | None:
        nonlocal failures
        Q = scaled_covariance(Q0, groups, theta)
        total = InnovationSummary(0.0, 0.0, 0, 0)
        try:
            for record in records:
                total = total + innovation_summary(make_filter(Q), record, nees_states)
        except (FilterDivergence, np.linalg.LinAlgError):
            failures += 1
            return None
        return total

    def objective(theta) -> float:
        summary = summarise(theta)
        if summary is None:
            return math.inf
        if criterion == "likelihood":
            return -summary.log_likelihood
        return math.log(summary.anis if criterion == "nis" else summary.anees) ** 2

    if options is None and method == "Nelder-Mead":
        options = {"xatol": 0.02, "fatol": 0.05, "maxfev": 200 * len(groups)}
    if method == "Nelder-Mead" and "initial_simplex" not in (options or {}):
        # scipy's default simplex moves a zero start by 0.00025: far too small to see the
        # likelihood change. One unit of θ is a factor e on a variance.
        options = {**(options or {}), "initial_simplex": _simplex(start, low, high)}
    optimum = scipy.optimize.minimize(
        objective,
        start,
        method=method,
        bounds=[(low, high)] * len(groups),
        options=options,
    )
    theta = np.clip(np.asarray(optimum.x, dtype=float), low, high)
    summary = summarise(theta)
    errors, notes = None, []
    if summary is None:
        status, success = 3, False
        notes.append("the filter diverged at the optimum")
        summary = InnovationSummary(math.nan, math.nan, 0, 0)
    else:
        status = 0 if optimum.success else (1 if optimum.status in (1, 2) else 2)
        success = bool(optimum.success)
        if standard_errors and criterion == "likelihood":
            errors = _standard_errors(objective, theta, float(optimum.fun))
            if errors is None:
                notes.append("the Hessian of the likelihood is not positive definite there")
    at_bound = (theta <= low + 1e-3) | (theta >= high - 1e-3)
    if at_bound.any():
        notes.append(f"groups {np.flatnonzero(at_bound).tolist()} ended at a bound")
    if failures:
        notes.append(f"{failures} evaluations diverged")
    return NoiseTuningResult(
        Q=scaled_covariance(Q0, groups, theta),
        log_scales=theta,
        std_scales=np.exp(0.5 * theta),
        standard_errors=errors,
        fun=float(optimum.fun),
        summary=summary,
        at_bound=at_bound,
        success=success,
        status=status,
        message="; ".join([str(optimum.message), *notes]),
        nfev=int(optimum.nfev),
        nit=int(getattr(optimum, "nit", 0)),
        failed_evaluations=failures,
        criterion=criterion,
    )


def _simplex(start: np.ndarray, low: float, high: float) -> np.ndarray:
    """The start and one vertex per coordinate one unit of θ away, inside the bounds."""
    vertices = np.tile(start, (start.size + 1, 1))
    for i in range(start.size):
        vertices[i + 1, i] += 1.0 if start[i] + 1.0 <= high else -1.0
    return np.clip(vertices, low, high)


def _standard_errors(objective, theta: np.ndarray, value: float, step: float = 0.05):
    """√diag(H⁻¹) of the objective's central-difference Hessian H at θ (the observed
    information of the negative log-likelihood), or None unless H is positive definite.

    The step of 0.05 in θ (5 % on a variance) is small against the confidence intervals of a
    tuning and large against the objective's rounding."""
    g = theta.size
    H = np.empty((g, g))
    basis = np.eye(g) * step
    for i in range(g):
        plus, minus = objective(theta + basis[i]), objective(theta - basis[i])
        H[i, i] = (plus - 2.0 * value + minus) / step**2
        for j in range(i):
            pp = objective(theta + basis[i] + basis[j])
            pm = objective(theta + basis[i] - basis[j])
            mp = objective(theta - basis[i] + basis[j])
            mm = objective(theta - basis[i] - basis[j])
            H[i, j] = H[j, i] = (pp - pm - mp + mm) / (4.0 * step**2)
    if not np.all(np.isfinite(H)):
        return None
    try:
        inverse_factor = np.linalg.inv(np.linalg.cholesky(H))  # H⁻¹ = L⁻ᵀ L⁻¹
    except np.linalg.LinAlgError:
        return None
    return np.sqrt(np.sum(inverse_factor**2, axis=0))
