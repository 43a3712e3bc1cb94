"""Statistics of correlated time series: block averaging and steady-state detection (numpy only).

``block_average(x)``
    Standard error of the mean of a correlated, stationary series by Flyvbjerg & Petersen (1989) blocking:
    the series is repeatedly halved by averaging neighbouring pairs; once blocks are longer than the
    correlation time, the naive standard error of the block means stops growing (the plateau) and equals the
    true one.  The plateau is found in three steps (issue 10 item 23):

    1. the first level k passing the hypothesis test of Jonsson (2018, Phys. Rev. E 98, 043304): at blocking
       level k, M_k = sum_{j >= k} n_j (gamma_j / sigma_j^2)^2, where gamma_j is the lag-1 autocovariance and
       sigma_j^2 the variance of the level-j block means (n_j of them), is chi^2 distributed with one degree
       of freedom per level if the block means from level k on are uncorrelated; k is the first level where
       M_k is below the (1 - alpha) chi^2 quantile.  Only levels with at least ``min_blocks`` blocks enter, and
       k must not be the last of them (the plateau is confirmed by at least one coarser level);
    2. the plateau value: the variance of the mean at level k, se_k^2 (1 + 2 max(rho_k, 0)) (rho_k the
       lag-1 autocorrelation of the level-k block means: a first-order correction for the correlation the
       test lets through), averaged with se_j^2 of the coarser levels that still have at least
       ``PLATEAU_BLOCKS`` (32) blocks.  Taking only level k (as before this item) is biased low when a slow mode with a small
       share of the variance raises the coarser levels;
    3. the window check: the plateau's block length must be at least the statistical inefficiency g it
       implies (g = variance of the mean / naive one, in samples; g < 1.5 needs no blocks).  Blocks shorter than g are not independent
       and the window is too short to tell: ``converged`` is False (measured on AR(1) series of n samples:
       without this check 37 % of windows with n/g = 6 were called converged, now 1 %; 24 % at n/g = 16,
       65 % at n/g = 40, all at n/g >= 100).

    If no level passes (too little data, a drifting series, or step 3 fails) the estimate is the largest
    corrected variance of the mean over the levels with at least ``min_blocks`` blocks and ``converged`` is
    False: then it is in all likelihood low (0.78 of the true error at n/g = 6, 0.91 at n/g = 14 for AR(1);
    0.6-0.77 before this item); ``n / correlation_time`` (the effective number of samples) tells how far
    from converged.  Measured calibration on AR(1) (400 series per case, rms of the estimate / exact error):
    0.97-1.00 for n/g >= 40, 0.95 at n/g = 16; 0.91 with a slow mode holding 90 % of the variance of the
    mean (8192 samples, statistical inefficiencies 5 and 400; 0.89 before).  A window of few effective
    samples also gives a noisy error: (mean - true)/error then scatters like Student's t, not like a normal.

``detect_steady_state(t, series_list)``
    Earliest time after which every series shows no drift (see its docstring for the rule).

``hold_steady_state(previous_t_steady, current, t)``
    The state a running simulation reports: once steady, it stays steady (see its docstring for the rule).

``relative_error_reached(x, target)``
    Whether the blocked standard error of the mean of x, relative to |mean|, is below ``target``.
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

__all__ = ["BlockAverage", "SteadyState", "block_average", "detect_steady_state", "hold_steady_state",
           "mean_with_error", "relative_error_reached"]


class BlockAverage(NamedTuple):
    """Result of :func:`block_average`.

    ``correlation_time`` is the statistical inefficiency in samples, (SE / SE_naive)^2: the number of samples
    per independent sample (1 for white noise; (1 + a)/(1 - a) for AR(1) with coefficient a; twice Sokal's
    integrated autocorrelation time).  The effective sample size is ``n / correlation_time``.
    """

    mean: float
    std_error: float
    block_size: int  # samples per block at the chosen level
    n_blocks: int  # blocks at the chosen level
    correlation_time: float  # [samples]
    converged: bool = True  # False when no plateau was found (the estimate is then conservative)


class SteadyState(NamedTuple):
    """Result of :func:`detect_steady_state`: ``t_steady = t[index]`` when ``steady``, else both None."""

    steady: bool
    t_steady: float | None
    index: int | None


def _norm_ppf(p: float) -> float:
    """Inverse standard normal CDF by bisection on math.erf (|error| < 1e-12)."""
    lo, hi = -40.0, 40.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if 0.5 * (1.0 + math.erf(mid / math.sqrt(2.0))) < p:
            lo = mid
        else:
            hi = mid
        if hi - lo < 1e-13:
            break
    return 0.5 * (lo + hi)


def _chi2_quantile(df: int, p: float) -> float:
    """Wilson-Hilferty approximation of the chi^2 quantile (within ~1 % for df >= 1 at p = 0.99)."""
    z = _norm_ppf(p)
    h = 2.0 / (9.0 * df)
    return df * max(1.0 - h + z * math.sqrt(h), 0.0) ** 3


PLATEAU_BLOCKS = 32  # levels with at least this many blocks enter the plateau average (step 2)


def block_average(x, *, min_blocks: int = 8, alpha: float = 0.01) -> BlockAverage:
    """Mean and standard error of the mean of a stationary, correlated series by blocking (module docstring).

    ``x``: 1D samples (equally spaced in time).  ``min_blocks``: fewest blocks a level may have to be used.
    ``alpha``: significance of the plateau test.  Raises ValueError for fewer than 2 or non-finite samples.
    """
    x = np.asarray(x, dtype=np.float64).ravel()
    n = x.size
    if n < 2:
        raise ValueError(f"block_average needs at least 2 samples, got {n}")
    if not np.all(np.isfinite(x)):
        raise ValueError("block_average: the series contains NaN or inf")
    mean = float(x.mean())
    if np.all(x == x[0]):
        # no fluctuation to estimate an error from (e.g. a load that no grain changed over the window): the
        # blocking of a constant whose mean is not exactly representable would see rounding at level 0 and zero
        # above it, a zero "plateau" and a zero correlation time
        return BlockAverage(float(x[0]), 0.0, 1, n, 1.0, False)

    se2, n_blk, size, term, rho1 = [], [], [], [], []
    y = x
    b = 1
    while y.size >= 2:
        m = y.size
        var = float(y.var())
        gamma = float(np.dot(y[:-1] - y.mean(), y[1:] - y.mean()) / m)
        se2.append(var / (m - 1))
        n_blk.append(m)
        size.append(b)
        term.append(m * (gamma / var) ** 2 if var > 0.0 else 0.0)
        rho1.append(gamma / var if var > 0.0 else 0.0)
        half = m // 2
        y = 0.5 * (y[0:2 * half:2] + y[1:2 * half:2])
        b *= 2

    candidates = [k for k in range(len(se2)) if n_blk[k] >= min_blocks]
    se2_naive = se2[0]
    if not candidates:  # fewer than min_blocks samples: the naive estimate, flagged
        return BlockAverage(mean, math.sqrt(se2_naive), 1, n, 1.0, False)

    def var_mean(j: int) -> float:  # variance of the mean from level j, first-order lag-1 correction
        return se2[j] * (1.0 + 2.0 * max(rho1[j], 0.0))

    chosen = None
    for k in candidates[:-1]:  # the plateau must be confirmed by at least one further level
        used = [term[j] for j in candidates if j >= k]
        if sum(used) <= _chi2_quantile(len(used), 1.0 - alpha):
            chosen = k
            break
    converged = False
    if chosen is not None:
        # the lag-1 correction at k only: at the coarser levels of a plateau rho_j is noise, and max(rho_j, 0)
        # of a few dozen blocks would bias white noise high by ~10 %
        plateau = [var_mean(chosen)] + [se2[j] for j in candidates if j > chosen and n_blk[j] >= PLATEAU_BLOCKS]
        variance = float(np.mean(plateau))
        g = variance / se2_naive if se2_naive > 0.0 else 1.0
        # blocks at least as long as the correlation they imply (step 3); nearly white samples (g < 1.5, the
        # estimate of g = 1 scatters above 1) need no blocks
        converged = size[chosen] >= g or g < 1.5
    if not converged:
        chosen = max(candidates, key=var_mean)
        variance = var_mean(chosen)
    g = variance / se2_naive if se2_naive > 0.0 else 1.0
    return BlockAverage(mean, math.sqrt(variance), size[chosen], n_blk[chosen], float(g), converged)


def mean_with_error(x) -> BlockAverage:
    """The one estimator of a time mean and its standard error used by the summary and postprocess.

    Non-finite samples are dropped; no sample gives (nan, nan), one sample (x, nan), both not converged;
    otherwise ``block_average`` (which flags windows too short to tell with ``converged = False``).
    """
    x = np.asarray(x, dtype=np.float64).ravel()
    x = x[np.isfinite(x)]
    if x.size == 0:
        return BlockAverage(float("nan"), float("nan"), 0, 0, float("nan"), False)
    if x.size == 1:
        return BlockAverage(float(x[0]), float("nan"), 1, 1, float("nan"), False)
    return block_average(x)


JACKKNIFE_BLOCKS = 10  # contiguous blocks of a window for the delete-one-block jackknife


def jackknife_error(estimate, n: int, n_blocks: int = JACKKNIFE_BLOCKS) -> np.ndarray:
    """Delete-one-block jackknife standard error of a statistic of ``n`` time-ordered samples (e.g. the argmax
    z_r of a window's mean profile, which no block error covers). The samples are cut into ``n_blocks``
    contiguous blocks of near-equal size; ``estimate(keep)`` (keep: a boolean mask of length n; a float or an
    array of them) is evaluated without each block in turn, and σ² = (B − 1)/B Σ_b (θ_b − θ̄)² (Efron & Stein
    1981), which for the mean of equal blocks is the standard error of the block means, std(ddof=1)/√B. Blocks
    much longer than the correlation time make the deletes independent. NaN where fewer than 2 blocks fit or a
    θ_b is not finite."""
    n_blocks = min(int(n_blocks), int(n))
    if n_blocks < 2:
        return np.asarray(math.nan)
    bounds = np.linspace(0, n, n_blocks + 1).round().astype(int)
    thetas = []
    for b in range(n_blocks):
        keep = np.ones(n, dtype=bool)
        keep[bounds[b]:bounds[b + 1]] = False
        thetas.append(np.asarray(estimate(keep), dtype=np.float64))
    thetas = np.array(thetas)
    if not np.all(np.isfinite(thetas)):
        return np.full(thetas.shape[1:], math.nan)
    return np.sqrt((n_blocks - 1) / n_blocks * np.sum((thetas - thetas.mean(axis=0)) ** 2, axis=0))


def _window_ok(t: np.ndarray, y: np.ndarray, min_samples: int, min_independent: float,
               slope_sigmas: float, halves_sigmas: float) -> bool:
    n = y.size
    if n < min_samples:
        return False
    tc = t - t.mean()
    stt = float(np.dot(tc, tc))
    if stt <= 0.0:
        return False
    ym = float(y.mean())
    slope = float(np.dot(tc, y - ym)) / stt
    resid = y - ym - slope * tc
    scale = max(float(np.abs(y).max()), 1e-300)

    ba = block_average(resid)
    if not ba.converged or n / ba.correlation_time < min_independent:
        return False
    sigma2 = float(np.dot(resid, resid)) / max(n - 2, 1)
    se_slope = math.sqrt(ba.correlation_time * sigma2 / stt)
    window = float(t[-1] - t[0])
    drift, se_drift = abs(slope) * window, se_slope * window
    if drift > slope_sigmas * se_drift + 1e-12 * scale:
        return False

    h = n // 2
    first, second = block_average(y[:h]), block_average(y[h:])
    combined = math.hypot(first.std_error, second.std_error)
    return abs(first.mean - second.mean) <= halves_sigmas * combined + 1e-12 * scale


def detect_steady_state(t, series_list, *, step_fraction: float = 0.05, max_start_fraction: float = 0.75,
                        min_samples: int = 64, min_independent: float = 16.0, slope_sigmas: float = 2.0,
                        halves_sigmas: float = 2.5) -> SteadyState:
    """Earliest time after which every series (e.g. Q(t) and M(t)) shows no drift.

    Rule.  Candidate start indices are i = round(c n) for c = 0, step_fraction, 2 step_fraction, ... up to
    ``max_start_fraction`` (so the steady window is at least 25 % of the record by default).  The first
    candidate at which every series passes all tests on its remaining window [t_i, t_end] is returned:

    1. enough data: at least ``min_samples`` samples, and a blocking plateau (``block_average`` converged on
       the detrended window) with at least ``min_independent`` effective independent samples
       (n / correlation_time);
    2. no trend: a least-squares line through the window has a total drift |slope| (t_end - t_i) of at most
       ``slope_sigmas`` (2) times its standard error, where the slope's standard error is inflated by the
       residuals' statistical inefficiency (the blocking-aware effective sample size);
    3. no step: the means of the first and second halves of the window agree within ``halves_sigmas`` (2.5)
       combined block standard errors.

    ``t``: (n,) sample times, increasing.  ``series_list``: one (n,) array, a sequence of them, or an
    (n_series, n) array.  Returns ``SteadyState(False, None, None)`` when no candidate passes.
    """
    t = np.asarray(t, dtype=np.float64).ravel()
    arr = np.asarray(series_list, dtype=np.float64) if not isinstance(series_list, (list, tuple)) else None
    if arr is not None and arr.ndim == 1:
        series = [arr]
    elif arr is not None:
        series = [np.asarray(s, dtype=np.float64).ravel() for s in arr]
    else:
        series = [np.asarray(s, dtype=np.float64).ravel() for s in series_list]
    n = t.size
    for s in series:
        if s.size != n:
            raise ValueError(f"detect_steady_state: a series has {s.size} samples but t has {n}")
        if not np.all(np.isfinite(s)):
            raise ValueError("detect_steady_state: a series contains NaN or inf")
    if not series or n < min_samples:
        return SteadyState(False, None, None)
    if not 0.0 < step_fraction <= 1.0:
        raise ValueError(f"step_fraction = {step_fraction}: must be in (0, 1]")

    n_steps = int(math.floor(max_start_fraction / step_fraction + 1e-9))
    starts = sorted({min(int(round(k * step_fraction * n)), n - 1) for k in range(n_steps + 1)})
    for i in starts:
        if all(_window_ok(t[i:], s[i:], min_samples, min_independent, slope_sigmas, halves_sigmas)
               for s in series):
            return SteadyState(True, float(t[i]), int(i))
    return SteadyState(False, None, None)


def hold_steady_state(previous_t_steady: float | None, current: SteadyState, t,
                      previous_check_passed: bool | None = True) -> SteadyState:
    """The reported steady state after one more check of a growing record: it never goes back to "not yet".

    Rule (issue 10 item 24; docs/scene_reference.md, "Steady state").  ``current`` is ``detect_steady_state`` on
    the whole record so far, ``previous_t_steady`` the start the run reported before (None: not yet steady),
    ``previous_check_passed`` whether the detector itself passed at the check before this one.

    - not steady before: steady only when this check and the one before it both pass (a short record can
      pass one check inside the transient: its blocking cannot see correlations longer than an eighth of
      it; two passes in a row, 5 time units apart in a run, are needed), then from this check's t_s;
    - steady before, and ``current`` passes: report ``current`` (t_s moves to where the evidence of the longer
      record puts it, earlier or later);
    - steady before, and ``current`` fails: keep reporting steady from ``previous_t_steady``.  A window that
      passed the tests of ``detect_steady_state`` twice in a row is not taken back by a failed later check
      (the detector's candidate starts move with the record length, and a fluctuation of a short record can
      fail the drift tests at one check and pass at the next); the caller logs the failed check.

    ``t``: (n,) sample times of the record (for the index of ``previous_t_steady``).
    """
    if previous_t_steady is None:
        return current if current.steady and previous_check_passed else SteadyState(False, None, None)
    if current.steady:
        return current
    t = np.asarray(t, dtype=np.float64).ravel()
    index = int(np.searchsorted(t, previous_t_steady - 1e-9 * max(1.0, abs(previous_t_steady))))
    return SteadyState(True, float(previous_t_steady), min(index, max(t.size - 1, 0)))


def relative_error_reached(x, target: float, *, min_samples: int = 64) -> bool:
    """True when ``x`` (the steady part of a series) has a converged blocked standard error of the mean
    below ``target`` * |mean| and at least ``min_samples`` samples."""
    x = np.asarray(x, dtype=np.float64).ravel()
    if x.size < max(min_samples, 2) or not np.all(np.isfinite(x)):
        return False
    ba = block_average(x)
    if not ba.converged or ba.mean == 0.0:
        return False
    return ba.std_error / abs(ba.mean) < target
