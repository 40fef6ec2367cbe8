"""EN 50318 contact-force statistics against closed-form results for sinusoidal forces."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal as sp_signal

from catsim_core.statistics import (
    ContactForceStatistics,
    contact_force_statistics,
    lowpass_zero_phase,
    max_uplift_mm,
)

DT_S = 1.0e-3
DURATION_S = 10.0
MEAN_N = 120.0
AMPLITUDE_N = 30.0
FREQUENCY_HZ = 2.0  # well inside the 20 Hz pass band


def _time(dt_s: float = DT_S, duration_s: float = DURATION_S) -> np.ndarray:
    return np.arange(round(duration_s / dt_s)) * dt_s


def _central_window(n: int, dt_s: float = DT_S, margin_s: float = 2.0) -> tuple[int, int]:
    # Far from both ends of the record, where the forward-backward filter has edge transients.
    margin = round(margin_s / dt_s)
    return margin, n - margin


def _sine_amplitude(x: np.ndarray, t_s: np.ndarray, frequency_Hz: float) -> float:
    """Amplitude of the frequency_Hz component by least squares over whole periods."""
    basis = np.column_stack([np.sin(2 * np.pi * frequency_Hz * t_s), np.cos(2 * np.pi * frequency_Hz * t_s)])
    coefficients, *_ = np.linalg.lstsq(basis, x, rcond=None)
    return float(np.hypot(*coefficients))


def test_sine_in_pass_band_gives_mean_and_rms_of_sine() -> None:
    t = _time()
    force = MEAN_N + AMPLITUDE_N * np.sin(2 * np.pi * FREQUENCY_HZ * t)
    window = _central_window(t.size)  # 6 s: 12 whole periods of 2 Hz

    stats = contact_force_statistics(force, DT_S, window)

    # Filter gain at 2 Hz: 1 / (1 + (2/20)^8) = 1 - 1e-8, below the tolerance.
    assert stats.mean_N == pytest.approx(MEAN_N, rel=1e-7)
    assert stats.std_N == pytest.approx(AMPLITUDE_N / np.sqrt(2.0), rel=1e-6)
    assert stats.max_N == pytest.approx(MEAN_N + AMPLITUDE_N, rel=1e-6)
    assert stats.min_N == pytest.approx(MEAN_N - AMPLITUDE_N, rel=1e-6)
    assert stats.n_samples == window[1] - window[0]
    assert stats.contact_loss_percent == 0.0
    assert stats.cutoff_Hz == 20.0


def test_statistical_extremes_are_mean_plus_minus_three_sigma() -> None:
    t = _time()
    rng = np.random.default_rng(50318)
    force = MEAN_N + AMPLITUDE_N * np.sin(2 * np.pi * FREQUENCY_HZ * t) + 5.0 * rng.standard_normal(t.size)

    stats = contact_force_statistics(force, DT_S, _central_window(t.size))

    assert stats.stat_max_N == pytest.approx(stats.mean_N + 3.0 * stats.std_N, rel=1e-15)
    assert stats.stat_min_N == pytest.approx(stats.mean_N - 3.0 * stats.std_N, rel=1e-15)


def test_std_is_population_std_of_filtered_window() -> None:
    t = _time()
    rng = np.random.default_rng(1)
    force = MEAN_N + 10.0 * rng.standard_normal(t.size)
    start, stop = _central_window(t.size)

    stats = contact_force_statistics(force, DT_S, (start, stop))

    filtered = lowpass_zero_phase(force, DT_S)[start:stop]
    assert stats.std_N == pytest.approx(np.sqrt(np.mean((filtered - filtered.mean()) ** 2)), rel=1e-12)


@pytest.mark.parametrize("order", [2, 4])
def test_attenuation_above_cutoff_is_squared_butterworth_magnitude(order: int) -> None:
    # 10 kHz sampling keeps the bilinear-transform frequency warping below 0.01 % at 60 Hz, so the digital
    # filter follows the analogue Butterworth formula (at 1 kHz 60 Hz would act like 60.64 Hz).
    dt_s = 1.0e-4
    cutoff_Hz, frequency_Hz = 20.0, 60.0
    t = _time(dt_s, duration_s=4.0)
    amplitude = 10.0
    x = amplitude * np.sin(2 * np.pi * frequency_Hz * t)

    y = lowpass_zero_phase(x, dt_s, cutoff_Hz=cutoff_Hz, order=order)

    start, stop = _central_window(t.size, dt_s, margin_s=1.0)
    measured = _sine_amplitude(y[start:stop], t[start:stop], frequency_Hz) / amplitude
    single_pass = 1.0 / np.sqrt(1.0 + (frequency_Hz / cutoff_Hz) ** (2 * order))
    assert measured == pytest.approx(single_pass**2, rel=0.02)


def test_filter_has_zero_phase_and_causal_filter_would_lag() -> None:
    t = _time()
    x = np.sin(2 * np.pi * FREQUENCY_HZ * t)
    start, stop = _central_window(t.size)
    lags = sp_signal.correlation_lags(stop - start, stop - start)

    zero_phase = lowpass_zero_phase(x, DT_S)[start:stop]
    lag_zero_phase = lags[np.argmax(sp_signal.correlate(zero_phase, x[start:stop]))]

    # The same filter run forward only lags by its group delay (about 21 ms at 2 Hz): shows the check
    # can see a lag at all.
    sos = sp_signal.butter(4, 20.0, fs=1.0 / DT_S, output="sos")
    causal = sp_signal.sosfilt(sos, x)[start:stop]
    lag_causal = lags[np.argmax(sp_signal.correlate(causal, x[start:stop]))]

    assert lag_zero_phase == 0
    assert lag_causal >= 10


@pytest.mark.parametrize("k", [0, 1, 7, 250])
def test_contact_loss_percent_counts_raw_samples_at_or_below_zero(k: int) -> None:
    t = _time()
    force = np.full(t.size, MEAN_N)
    start, stop = _central_window(t.size)
    n = stop - start
    lost = start + 10 * np.arange(k)
    force[lost] = 0.0
    force[lost[::2]] = -3.0  # negative (penalty overshoot) counts as loss too
    force[lost + 5] = 1e-12  # tiny but positive: still in contact
    force[: start // 2] = 0.0  # losses outside the window do not count

    stats = contact_force_statistics(force, DT_S, (start, stop))

    assert stats.contact_loss_percent == pytest.approx(100.0 * k / n, rel=1e-12)


def test_window_mask_and_index_pair_agree() -> None:
    t = _time()
    rng = np.random.default_rng(7)
    force = MEAN_N + AMPLITUDE_N * np.sin(2 * np.pi * FREQUENCY_HZ * t) + rng.standard_normal(t.size)
    start, stop = 2500, 7300
    mask = np.zeros(t.size, dtype=bool)
    mask[start:stop] = True

    assert contact_force_statistics(force, DT_S, mask) == contact_force_statistics(force, DT_S, (start, stop))


def test_as_dict_has_exactly_the_field_names() -> None:
    t = _time()
    stats = contact_force_statistics(np.full(t.size, MEAN_N), DT_S, (1000, 9000))

    assert isinstance(stats, ContactForceStatistics)
    assert list(stats.as_dict()) == [
        "mean_N", "std_N", "stat_max_N", "stat_min_N", "max_N", "min_N",
        "contact_loss_percent", "n_samples", "cutoff_Hz",
    ]
    assert stats.as_dict()["n_samples"] == 8000


@pytest.mark.parametrize("dt_s", [0.0, -1e-3, float("nan"), float("inf")])
def test_bad_time_step_raises_naming_dt(dt_s: float) -> None:
    with pytest.raises(ValueError, match="dt_s"):
        lowpass_zero_phase(np.ones(1000), dt_s)
    with pytest.raises(ValueError, match="dt_s"):
        contact_force_statistics(np.ones(1000), dt_s, (0, 1000))


def test_cutoff_at_or_above_nyquist_raises_naming_cutoff() -> None:
    with pytest.raises(ValueError, match="cutoff_Hz"):
        lowpass_zero_phase(np.ones(1000), 0.02, cutoff_Hz=25.0)  # Nyquist 25 Hz
    with pytest.raises(ValueError, match="cutoff_Hz"):
        lowpass_zero_phase(np.ones(1000), DT_S, cutoff_Hz=0.0)


def test_bad_windows_raise() -> None:
    force = np.full(1000, MEAN_N)
    with pytest.raises(ValueError, match="empty"):
        contact_force_statistics(force, DT_S, (500, 500))
    with pytest.raises(ValueError, match="empty"):
        contact_force_statistics(force, DT_S, np.zeros(1000, dtype=bool))
    with pytest.raises(ValueError, match="shape"):
        contact_force_statistics(force, DT_S, np.ones(999, dtype=bool))
    with pytest.raises(ValueError, match="start"):
        contact_force_statistics(force, DT_S, (0, 1001))
    with pytest.raises(ValueError, match="boolean"):
        contact_force_statistics(force, DT_S, np.arange(1000))


def test_too_short_or_non_finite_signal_raises() -> None:
    with pytest.raises(ValueError, match="samples"):
        lowpass_zero_phase(np.ones(10), DT_S)
    with pytest.raises(ValueError, match="NaN"):
        lowpass_zero_phase(np.r_[np.ones(100), np.nan], DT_S)


def test_max_uplift_is_window_maximum_over_supports_in_mm() -> None:
    n_steps = 1000
    uplift = np.zeros((n_steps, 3))
    uplift[400, 1] = 0.0522  # inside the window
    uplift[450, 2] = 0.0301
    uplift[50, 0] = 0.0800  # outside the window: ignored
    mask = np.zeros(n_steps, dtype=bool)
    mask[200:800] = True

    assert max_uplift_mm(uplift, mask) == pytest.approx(52.2, rel=1e-12)
    assert max_uplift_mm(uplift, (200, 800)) == pytest.approx(52.2, rel=1e-12)
    assert max_uplift_mm(uplift[:, 2], mask) == pytest.approx(30.1, rel=1e-12)
    with pytest.raises(ValueError, match="empty"):
        max_uplift_mm(uplift, (10, 10))


def test_support_zone_statistics_of_a_ripple_before_each_support() -> None:
    """A constant force inside the spans and a sine of amplitude A (mean F0) in the last 5 m before each
    support: the stretches' standard deviation is A / sqrt(2), the spans' 0, the stretches' maximum F0 + A;
    forces <= 0 there count as contact loss."""
    from catsim_core.statistics import support_zone_statistics

    x = np.arange(0.0, 200.0, 0.01)
    supports = np.array([0.0, 60.0, 120.0, 180.0])
    force = np.full_like(x, 100.0)
    amp, f0 = 40.0, 100.0
    ahead = supports[None, :] - x[:, None]
    before = np.any((ahead > 0) & (ahead <= 5.0), axis=1)
    force[before] = f0 + amp * np.sin(2 * np.pi * x[before] / 0.25)  # 20 periods in each 5 m stretch
    force[np.flatnonzero(before)[:7]] = 0.0  # seven samples lost, in the stretch before 60 m
    window = (x >= 50.0) & (x <= 190.0)
    z = support_zone_statistics(force, x, supports, window)
    assert z is not None
    in_zone = before & window
    assert z.n_samples == int(in_zone.sum())  # the stretches before 60, 120 and 180 m
    assert z.contact_loss_percent == pytest.approx(100.0 * 7 / z.n_samples)
    # the 0.01 m sampling misses the crest by at most half a sample: A (1 - cos(2 pi 0.005 / 0.25))
    assert f0 + amp - amp * (1 - math.cos(2 * math.pi * 0.005 / 0.25)) <= z.raw_max_N <= f0 + amp
    assert z.inside_raw_std_N == pytest.approx(0.0, abs=1e-12)
    later = support_zone_statistics(force, x, supports, x >= 100.0)  # the lost samples outside the window
    assert later is not None
    assert later.contact_loss_percent == 0.0
    assert later.raw_std_N == pytest.approx(amp / math.sqrt(2), rel=2e-3)
    assert support_zone_statistics(force, x, np.zeros(0), window) is None
    # a window ending 5 m before a support holds one sample of its stretch: no spread to give (was std 0)
    assert support_zone_statistics(force, x, supports, (x >= 30.0) & (x <= 55.005)) is None
    assert support_zone_statistics(force, x, supports, (x >= 30.0) & (x <= 55.015)).n_samples == 2
