"""Block averaging and steady-state detection against closed forms (demcouple/diagnostics/steady_averages.py)."""
import io
import math

import numpy as np
import pytest

from demcouple.progress import ProgressBar
from demcouple.diagnostics.steady_averages import (SteadyState, block_average, detect_steady_state, hold_steady_state,
                                  mean_with_error, relative_error_reached)


def ar1(n, a, rng, sigma=1.0):
    """Stationary AR(1): x_i = a x_{i-1} + e_i with unit (sigma^2) stationary variance."""
    e = rng.standard_normal(n) * sigma * math.sqrt(1.0 - a * a)
    x = np.empty(n)
    x[0] = rng.standard_normal() * sigma
    for i in range(1, n):
        x[i] = a * x[i - 1] + e[i]
    return x


def ar1_standard_error(n, a, sigma=1.0):
    """Closed form sqrt(var of the mean) ~ sigma/sqrt(n) sqrt((1 + a)/(1 - a))."""
    return sigma / math.sqrt(n) * math.sqrt((1.0 + a) / (1.0 - a))


# --- block_average ----------------------------------------------------------------------------------------
def test_white_noise():
    n = 2**14
    x = np.random.default_rng(0).standard_normal(n) * 3.0 + 7.0
    ba = block_average(x)
    assert ba.converged
    assert ba.mean == pytest.approx(x.mean())
    assert ba.std_error == pytest.approx(3.0 / math.sqrt(n), rel=0.05)
    assert ba.correlation_time == pytest.approx(1.0, abs=0.1)


@pytest.mark.parametrize("a", [0.5, 0.9])
def test_ar1_matches_the_closed_form(a):
    n = 2**15
    ratios = []
    for seed in range(3):
        ba = block_average(ar1(n, a, np.random.default_rng(seed)))
        assert ba.converged and ba.n_blocks >= 8
        ratios.append(ba.std_error / ar1_standard_error(n, a))
        assert ba.correlation_time == pytest.approx((1 + a) / (1 - a), rel=0.3)
    assert np.mean(ratios) == pytest.approx(1.0, abs=0.1)
    # and clearly larger than the naive estimate that ignores the correlation
    assert np.mean(ratios) > 1.5 * math.sqrt((1 - a) / (1 + a))


def test_ar1_standard_error_is_larger_than_naive():
    x = ar1(2**14, 0.95, np.random.default_rng(1))
    ba = block_average(x)
    naive = x.std(ddof=1) / math.sqrt(x.size)
    assert ba.std_error > 3.0 * naive
    assert ba.block_size > 1


def test_short_and_constant_series():
    assert block_average(np.full(100, 2.0)).std_error == 0.0
    # a constant whose mean rounds (the M* of a run where no grain crossed z_r: a sweep point's summary divided
    # by its zero correlation time): no error, one sample per block, flagged as not converged
    flat = block_average(np.full(49, 0.199900061730182))
    assert flat.std_error == 0.0 and flat.correlation_time == 1.0 and not flat.converged
    assert flat.mean == 0.199900061730182
    short = block_average([1.0, 2.0, 3.0])
    assert not short.converged and short.n_blocks == 3
    with pytest.raises(ValueError):
        block_average([1.0])
    with pytest.raises(ValueError):
        block_average([1.0, np.nan, 2.0])


def ar1_ensemble(n_series, n, a, rng):
    """(n_series, n) independent stationary AR(1) series with unit variance (vectorised over series)."""
    e = rng.standard_normal((n_series, n)) * math.sqrt(1.0 - a * a)
    x = np.empty((n_series, n))
    x[:, 0] = rng.standard_normal(n_series)
    for i in range(1, n):
        x[:, i] = a * x[:, i - 1] + e[:, i]
    return x


def ar1_exact_standard_error(n, a):
    """sqrt(var of the mean) of n samples of unit-variance AR(1), exact: (1 + 2 sum_k (1 - k/n) a^k) / n."""
    k = np.arange(1, n)
    return math.sqrt((1.0 + 2.0 * np.sum((1.0 - k / n) * a**k)) / n)


def test_window_too_short_is_flagged():
    """Issue 10 item 23: 800 samples with a statistical inefficiency g = 140 (Q(t) of a 20 d slab over 40 time
    units) hold ~6 independent samples; blocks long enough for a plateau leave fewer than 8 blocks, so the
    estimate must say it did not converge (before: 37 % of such windows were called converged), and the
    error it gives is not the naive one."""
    g = 140.0
    a = (g - 1.0) / (g + 1.0)
    x = ar1_ensemble(40, 800, a, np.random.default_rng(7))
    results = [block_average(row) for row in x]
    assert sum(r.converged for r in results) <= 2
    exact = ar1_exact_standard_error(800, a)
    rms = math.sqrt(np.mean([r.std_error**2 for r in results]))
    assert 0.6 * exact < rms < 1.2 * exact
    assert np.median([800 / r.correlation_time for r in results]) < 16  # and says how few samples it had


@pytest.mark.parametrize("n, g", [(2000, 20.0), (8000, 50.0)])
def test_ar1_ensemble_calibration(n, g):
    """Over 64 AR(1) windows with n/g >= 100 the error bars are honest: the rms estimate is the exact standard
    error of the mean within 10 %, and about 95 % of the means lie within 2 of their own error bars."""
    a = (g - 1.0) / (g + 1.0)
    x = ar1_ensemble(64, n, a, np.random.default_rng(int(g)))
    results = [block_average(row) for row in x]
    assert sum(r.converged for r in results) >= 60
    se = np.array([r.std_error for r in results])
    exact = ar1_exact_standard_error(n, a)
    assert math.sqrt(np.mean(se**2)) == pytest.approx(exact, rel=0.1)
    z = x.mean(axis=1) / se
    assert np.mean(np.abs(z) < 2.0) >= 0.85  # binomial(64, 0.95): below 0.85 with probability < 0.5 %


def test_mean_with_error_edges():
    assert math.isnan(mean_with_error([]).mean) and not mean_with_error([]).converged
    one = mean_with_error([3.0, np.nan])
    assert one.mean == 3.0 and math.isnan(one.std_error) and not one.converged
    x = ar1(4096, 0.8, np.random.default_rng(8))
    assert mean_with_error(np.append(x, np.inf)) == block_average(x)


def test_one_estimator_for_summary_and_postprocess():
    """summary.json (simulation.py, diagnostics/bed_surface.py) and `demcouple analyze` (postprocess.transport.block_sem) give
    the same error for the same series (before: postprocess used 10 fixed blocks, 0.128 here against 0.139)."""
    from postprocess.transport import block_sem

    x = ar1_ensemble(1, 800, 139.0 / 141.0, np.random.default_rng(9))[0]
    assert block_sem(x) == mean_with_error(x).std_error
    assert math.isnan(block_sem([1.0]))


def test_drift_does_not_converge():
    t = np.linspace(0.0, 1.0, 4096)
    ba = block_average(t + 0.01 * np.random.default_rng(3).standard_normal(t.size))
    assert not ba.converged


# --- detect_steady_state ----------------------------------------------------------------------------------
N, T_END, TAU = 4000, 100.0, 10.0
TIME = np.linspace(0.0, T_END, N)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_relaxation_plus_ar1_noise(seed):
    rng = np.random.default_rng(seed)
    q = 2.0 + 10.0 * np.exp(-TIME / TAU) + ar1(N, 0.9, rng)
    m = 1.0 - 5.0 * np.exp(-TIME / TAU) + 0.5 * ar1(N, 0.8, rng)
    state = detect_steady_state(TIME, [q, m])
    assert isinstance(state, SteadyState) and state.steady
    assert 1.5 * TAU <= state.t_steady <= 0.8 * T_END
    assert TIME[state.index] == state.t_steady


@pytest.mark.parametrize("seed", [0, 1, 3])
def test_stationary_noise_is_steady_from_the_start(seed):
    rng = np.random.default_rng(seed)
    state = detect_steady_state(TIME, [ar1(N, 0.9, rng), ar1(N, 0.5, rng)])
    assert state.steady and state.t_steady <= 0.1 * T_END


def test_linear_ramp_is_never_steady():
    assert detect_steady_state(TIME, 0.05 * TIME) == SteadyState(False, None, None)
    rng = np.random.default_rng(4)
    noisy = 0.2 * TIME + ar1(N, 0.9, rng)  # 20 sigma over the record
    assert not detect_steady_state(TIME, noisy).steady
    # one drifting series among stationary ones is enough to fail
    assert not detect_steady_state(TIME, [ar1(N, 0.5, rng), noisy]).steady


def test_too_short_record():
    assert not detect_steady_state(TIME[:20], np.zeros(20)).steady
    with pytest.raises(ValueError):
        detect_steady_state(TIME, [np.zeros(N - 1)])


def flipping_record(seed=6, n=4000, dt=0.05):
    """A relaxation with slow AR(1) noise (correlation ~100 samples, as Q(t) of a 20 d slab) whose detector
    result, checked every 100 samples on the growing record, goes yes -> not yet -> yes (seed 6: three times)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * dt
    q = 1.0 + 2.0 * np.exp(-t / 10.0) + 0.3 * ar1(n, 0.98, rng)
    m = 1.0 - 1.0 * np.exp(-t / 10.0) + 0.2 * ar1(n, 0.98, rng)
    return t, q, m


def test_held_steady_state_does_not_flip():
    """Issue 10 item 24: steady from the second passing check in a row; once reported steady, every later
    report is steady; t_s moves only on a check that passes (to that check's t_s); a failed check keeps the
    previous t_s."""
    t, q, m = flipping_record()
    raw, held, t_s = [], [], None
    for k in range(100, t.size + 1, 100):
        current = detect_steady_state(t[:k], [q[:k], m[:k]])
        state = hold_steady_state(t_s, current, t[:k], bool(raw) and raw[-1])
        if t_s is not None:
            assert state.steady
            assert state.t_steady == (current.t_steady if current.steady else t_s)
        if state.steady:
            assert t[:k][state.index] == pytest.approx(state.t_steady)
        t_s = state.t_steady if state.steady else None
        raw.append(current.steady)
        held.append(state.steady)
    flips = sum(a and not b for a, b in zip(raw, raw[1:]))
    assert flips >= 2  # the record does make the bare detector flip
    first = held.index(True)
    assert all(held[first:]) and not any(held[:first])
    assert raw[first] and raw[first - 1]  # two passes in a row
    assert not any(a and b for a, b in zip(raw[:first - 1], raw[1:first]))  # and the first such pair
    assert hold_steady_state(None, SteadyState(False, None, None), t) == SteadyState(False, None, None)
    once = SteadyState(True, 5.0, 100)
    assert hold_steady_state(None, once, t, previous_check_passed=False) == SteadyState(False, None, None)


def test_relative_error_reached():
    rng = np.random.default_rng(5)
    x = 10.0 + ar1(2**13, 0.8, rng)
    se = block_average(x).std_error / 10.0
    assert relative_error_reached(x, 2.0 * se)
    assert not relative_error_reached(x, 0.5 * se)
    assert not relative_error_reached(x[:10], 1.0)


# --- progress bar (demcouple/progress.py) -----------------------------------------------------------------
class FakeClock:
    def __init__(self):
        self.now = 0.0

    def __call__(self):
        return self.now


class FakeTTY(io.StringIO):
    def isatty(self):
        return True


def test_progress_plain_lines_every_ten_percent():
    out, clock = io.StringIO(), FakeClock()
    bar = ProgressBar(100.0, stream=out, clock=clock)
    assert not bar.enabled  # StringIO is not a TTY
    for i in range(1001):
        clock.now += 0.01
        bar.update(i * 0.1, 1e4, steady=i > 500, t_steady=40.1)
    bar.close()
    lines = out.getvalue().splitlines()
    assert 10 <= len(lines) <= 12 and "\r" not in out.getvalue()
    assert "steady: not yet" in lines[1] and "steady: yes (t_s=40.1)" in lines[-1]
    assert "t = 100/100 sqrt(d/g~)" in lines[-1]


def test_progress_bar_rate_limited_on_a_tty():
    out, clock = FakeTTY(), FakeClock()
    bar = ProgressBar(10.0, stream=out, clock=clock)
    assert bar.enabled
    for i in range(100):  # 100 updates in 1 s of wall clock -> about 4 renders
        clock.now += 0.01
        bar.update(i * 0.05, 2e4, steady=None)
    renders = out.getvalue().count("\r")
    assert 3 <= renders <= 6
    bar.close()
    text = out.getvalue()
    assert text.endswith("\n") and "[" in text and "steps/s" in text


# --- the steady state a run reports (demcouple/simulation.py, update_steady_state) -----------------------
def test_simulation_reports_steady_without_flipping(make_scene, tmp_path):
    """Issue 10 item 24 on the run's own path: the progress lines and summary.json of a Simulation fed the
    flipping record (one detector check per 5 time units, as the run loop does) say "steady: yes" from the
    first passing check on, never "not yet" again (before the fix: yes -> not yet -> yes, each with another
    t_s), and summary.json's t_steady is the last reported one."""
    from demcouple import api
    from demcouple.simulation import STEADY_CHECK_INTERVAL

    scene = make_scene(fluid={"backend": "none"})
    sim = api.prepare(scene, tmp_path)
    t, q, m = flipping_record()
    out = io.StringIO()
    bar = ProgressBar(float(t[-1]), stream=out, enabled=False)
    every = int(round(STEADY_CHECK_INTERVAL / (t[1] - t[0])))
    lines = []
    for k in range(every, t.size + 1, every):
        sim.series["t"], sim.series["Q"], sim.series["M"] = list(t[:k]), list(q[:k]), list(m[:k])
        sim.time = float(t[k - 1])
        sim.update_steady_state()
        lines.append(bar.format(sim.time, None, sim.steady, t_steady=sim.t_steady))
    said = ["yes" if "steady: yes" in line else "no" for line in lines]
    assert "yes" in said
    first = said.index("yes")
    assert said[first:] == ["yes"] * (len(said) - first), said
    for name in ("Q_star", "M_star", "D_c_star", "D_d_star"):
        sim.series[name] = list(q) if name == "Q_star" else list(m)
    summary = sim.summary()
    assert summary["steady"] is True and summary["t_steady"] == sim.t_steady
    assert isinstance(summary["steady_final_check"], bool)
    # item 23: the summary says whether its error bar converged and how many independent samples it rests on
    window = q[t >= summary["steady_from"]]
    ba = mean_with_error(window)
    assert summary["Q_star_err"] == ba.std_error and summary["Q_star_err_converged"] is ba.converged
    assert summary["Q_star_n_effective"] == pytest.approx(window.size / ba.correlation_time)


def test_the_jackknife_of_a_mean_is_the_standard_error_of_its_block_means():
    """Closed form: for the mean of B equal blocks the delete-one-block jackknife variance is
    (B − 1)/B Σ (θ_b − θ̄)² = var(block means, ddof=1)/B."""
    from demcouple.diagnostics.steady_averages import jackknife_error

    x = np.random.default_rng(7).normal(size=1000) + np.repeat(np.arange(10.0), 100)  # blocks differ in mean
    err = jackknife_error(lambda keep: x[keep].mean(), x.size, 10)
    block_means = x.reshape(10, 100).mean(axis=1)
    assert float(err) == pytest.approx(block_means.std(ddof=1) / np.sqrt(10), rel=1e-12)
    pair = jackknife_error(lambda keep: (x[keep].mean(), 2.0 * x[keep].mean()), x.size, 10)
    assert pair.shape == (2,) and pair[1] == pytest.approx(2.0 * pair[0], rel=1e-12)
    assert np.isnan(jackknife_error(lambda keep: x[keep].mean(), 1, 10))  # one sample: no blocks to delete
    assert np.isnan(jackknife_error(lambda keep: np.nan, x.size, 10))
