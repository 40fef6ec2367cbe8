"""Contact-force statistics after EN 50317 / EN 50318.

The evaluation of a pantograph passage follows EN 50318:2002 (validation of simulation) and EN 50317
(measurement):

1. the contact force of one pantograph is low-pass filtered at 20 Hz with a zero-phase filter,
2. a window is cut out of the filtered record (the central spans of the line),
3. over that window::

       F_m      = mean(F_filt)
       sigma    = sqrt(mean((F_filt - F_m)^2))          (population standard deviation, ddof = 0)
       stat max = F_m + 3 sigma,   stat min = F_m - 3 sigma
       max, min = extremes of F_filt
       loss %   = 100 * #(F_raw <= 0) / n               (raw, unfiltered force)

4. the raw force in the last metres before each support (the steady arm, the line's hard point) against the
   raw force inside the spans (:func:`support_zone_statistics`; not part of the standards: where a model's
   or a line's force is roughest, and whether a finer mesh or step changes it),
5. the uplift at a support is the largest vertical displacement of the contact wire at a steady arm,
   relative to its static position, over the same window (unfiltered).

Filtering runs on the *whole* record and the window is cut afterwards. A forward-backward filter starts and
ends with edge transients of a few filter time constants (about 20 ms for a 4th-order 20 Hz Butterworth);
filtering first and cutting second keeps them out of the window, provided the window starts and ends some
0.1 s away from the ends of the record. Cutting first and filtering the short piece would put the transients
inside the statistics.

Contact loss is counted on the raw force because the low-pass filter smears a short loss (force exactly 0)
into positive neighbours and could hide it, or produce negative values where there was no loss.

The functions work on one force signal; with several pantographs the caller loops over them.

References
----------
EN 50318:2002, Railway applications - Current collection systems - Validation of simulation of the dynamic
interaction between pantograph and overhead contact line, sections 6 and 7.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import signal as sp_signal

__all__ = [
    "ContactForceStatistics",
    "SupportZoneStatistics",
    "contact_force_statistics",
    "lowpass_zero_phase",
    "max_uplift_mm",
    "support_zone_statistics",
]

#: A window: a boolean mask over the samples, or a half-open ``(start_index, stop_index)`` pair.
Window = ArrayLike | tuple[int, int]


def _butterworth_sos(dt_s: float, cutoff_Hz: float, order: int) -> NDArray[np.float64]:
    """Checked second-order sections of a digital Butterworth low-pass, shape (n_sections, 6)."""
    if not (np.isfinite(dt_s) and dt_s > 0.0):
        raise ValueError(f"dt_s must be a finite time step > 0 s, got dt_s = {dt_s!r} s")
    if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or order < 1:
        raise ValueError(f"order must be an integer >= 1, got order = {order!r}")
    nyquist_Hz = 0.5 / dt_s
    if not (np.isfinite(cutoff_Hz) and 0.0 < cutoff_Hz < nyquist_Hz):
        raise ValueError(
            f"cutoff_Hz must lie strictly between 0 Hz and the Nyquist frequency 1 / (2 dt_s) = "
            f"{nyquist_Hz:g} Hz, got cutoff_Hz = {cutoff_Hz!r} Hz"
        )
    return np.asarray(sp_signal.butter(int(order), cutoff_Hz, btype="lowpass", fs=1.0 / dt_s, output="sos"))


def lowpass_zero_phase(
    signal: ArrayLike, dt_s: float, cutoff_Hz: float = 20.0, order: int = 4
) -> NDArray[np.float64]:
    """Low-pass filter a uniformly sampled signal without phase shift.

    A digital Butterworth filter of the given order (bilinear transform with pre-warping, so the -3 dB point
    is exactly at ``cutoff_Hz``) is run forward and then backward (``scipy.signal.sosfiltfilt``). The phase
    shifts of the two passes cancel and the magnitude response is squared::

        |H_ff(f)| = |H(f)|^2 = 1 / (1 + (f' / f_c)^(2 order))

    where ``f'`` is the pre-warped frequency, ``f' = f_c tan(pi f dt) / tan(pi f_c dt)``. It tends to ``f``
    as the sampling rate grows (60 Hz maps to 60.64 Hz at 1 kHz and to 60.006 Hz at 10 kHz for a 20 Hz
    cut-off); the pass band, where the statistics live, is hardly affected.

    Filter the whole record and cut the evaluation window afterwards: the forward-backward pass has edge
    transients of a few filter time constants at both ends of the record, which then stay outside the
    window.

    Parameters
    ----------
    signal : array_like, shape (n,)
        Uniformly sampled signal, any unit (the output has the same unit). Must be finite.
    dt_s : float
        Sampling interval in s, > 0.
    cutoff_Hz : float, optional
        -3 dB frequency of the single pass in Hz, 0 < cutoff_Hz < 1 / (2 dt_s). Default 20 Hz (EN 50318).
    order : int, optional
        Butterworth order of the single pass, >= 1. Default 4.

    Returns
    -------
    numpy.ndarray, shape (n,)
        Filtered signal, float64.

    Raises
    ------
    ValueError
        If ``dt_s`` is not > 0, ``cutoff_Hz`` is not below the Nyquist frequency, ``order`` is not a positive
        integer, the signal is not one-dimensional and finite, or it is too short for the filter padding.
    """
    sos = _butterworth_sos(dt_s, cutoff_Hz, order)
    x = np.asarray(signal, dtype=np.float64)
    if x.ndim != 1:
        raise ValueError(f"signal must be one-dimensional, shape (n,), got shape {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ValueError("signal contains NaN or infinite values; the filter would spread them over the record")
    # Same padding length as sosfiltfilt's default, computed here so the length check below and scipy agree.
    n_taps = 2 * sos.shape[0] + 1 - min(int(np.sum(sos[:, 2] == 0)), int(np.sum(sos[:, 5] == 0)))
    padlen = 3 * n_taps
    if x.size <= padlen:
        raise ValueError(
            f"signal has {x.size} samples; a zero-phase Butterworth filter of order {order} needs more than "
            f"{padlen} samples"
        )
    return np.asarray(sp_signal.sosfiltfilt(sos, x, padlen=padlen), dtype=np.float64)


def _window_mask(window: Window, n: int) -> NDArray[np.bool_]:
    """Checked boolean mask of shape (n,) from a mask or a half-open ``(start_index, stop_index)`` pair."""
    if isinstance(window, tuple) and len(window) == 2 and not isinstance(window[0], (bool, np.bool_)):
        start, stop = window
        if not all(isinstance(i, (int, np.integer)) for i in (start, stop)):
            raise ValueError(f"window index pair must hold two integers, got window = {window!r}")
        if not 0 <= start <= stop <= n:
            raise ValueError(
                f"window (start_index, stop_index) must satisfy 0 <= start <= stop <= {n} (number of "
                f"samples), got window = ({start}, {stop})"
            )
        mask = np.zeros(n, dtype=bool)
        mask[start:stop] = True
        return mask
    mask = np.asarray(window)
    if mask.dtype != np.bool_:
        raise ValueError(
            f"window must be a boolean mask or a (start_index, stop_index) pair, got an array of dtype "
            f"{mask.dtype}"
        )
    if mask.shape != (n,):
        raise ValueError(f"window mask must have shape ({n},) like the signal, got shape {mask.shape}")
    return mask


@dataclass(frozen=True)
class ContactForceStatistics:
    """EN 50318 statistics of one pantograph's contact force over an evaluation window.

    Attributes
    ----------
    mean_N : float
        Mean of the filtered force F_m, N.
    std_N : float
        Population standard deviation (ddof = 0) of the filtered force sigma, N.
    stat_max_N : float
        Statistical maximum F_m + 3 sigma, N.
    stat_min_N : float
        Statistical minimum F_m - 3 sigma, N.
    max_N : float
        Largest filtered force in the window, N.
    min_N : float
        Smallest filtered force in the window, N.
    contact_loss_percent : float
        Share of window samples whose raw (unfiltered) force is <= 0, in percent (0 to 100).
    n_samples : int
        Number of samples in the window.
    cutoff_Hz : float
        Low-pass cut-off frequency used, Hz.
    """

    mean_N: float
    std_N: float
    stat_max_N: float
    stat_min_N: float
    max_N: float
    min_N: float
    contact_loss_percent: float
    n_samples: int
    cutoff_Hz: float

    def as_dict(self) -> dict[str, float | int]:
        """Return the statistics as a plain dict keyed by the attribute names (JSON-ready)."""
        return asdict(self)


def contact_force_statistics(
    force_N: ArrayLike, dt_s: float, window: Window, *, cutoff_Hz: float = 20.0
) -> ContactForceStatistics:
    """Evaluate the EN 50318 contact-force statistics of one pantograph.

    The whole record is filtered with :func:`lowpass_zero_phase` (4th-order Butterworth, forward-backward)
    and the window is cut afterwards, so the filter's edge transients stay outside the window when the
    window keeps some 0.1 s away from the ends of the record.

    The standard deviation is the population value (ddof = 0), ``sqrt(mean((F - F_m)^2))``: the window is
    the whole passage being described, not a sample from which a larger population is estimated, and with
    thousands of samples the difference to ddof = 1 is far below the EN 50318 tolerance bands anyway.

    Parameters
    ----------
    force_N : array_like, shape (n,)
        Raw contact force of one pantograph in N, sampled every ``dt_s``; positive pressing on the wire,
        0 (or below) when contact is lost.
    dt_s : float
        Sampling interval in s, > 0.
    window : array_like of bool, shape (n,), or tuple of (int, int)
        Evaluation window: a boolean mask over the samples, or a half-open index pair
        ``(start_index, stop_index)`` as in ``force_N[start_index:stop_index]``.
    cutoff_Hz : float, optional
        Low-pass cut-off in Hz. Default 20 Hz (EN 50318).

    Returns
    -------
    ContactForceStatistics
        Statistics over the window.

    Raises
    ------
    ValueError
        If the window is empty, has the wrong shape or type, or an argument of :func:`lowpass_zero_phase` is
        invalid.
    """
    raw = np.asarray(force_N, dtype=np.float64)
    if raw.ndim != 1:
        raise ValueError(f"force_N must be one-dimensional, shape (n,), got shape {raw.shape}")
    mask = _window_mask(window, raw.size)
    n_samples = int(np.count_nonzero(mask))
    if n_samples == 0:
        raise ValueError("the evaluation window is empty: it selects no sample of force_N")
    filtered = lowpass_zero_phase(raw, dt_s, cutoff_Hz=cutoff_Hz)[mask]
    mean = float(np.mean(filtered))
    std = float(np.std(filtered, ddof=0))
    n_lost = int(np.count_nonzero(raw[mask] <= 0.0))
    return ContactForceStatistics(
        mean_N=mean,
        std_N=std,
        stat_max_N=mean + 3.0 * std,
        stat_min_N=mean - 3.0 * std,
        max_N=float(np.max(filtered)),
        min_N=float(np.min(filtered)),
        contact_loss_percent=100.0 * n_lost / n_samples,
        n_samples=n_samples,
        cutoff_Hz=float(cutoff_Hz),
    )


def max_uplift_mm(uplift_m: ArrayLike, window_mask: Window) -> float:
    """Largest uplift of the contact wire at the supports over the evaluation window.

    EN 50318 evaluates the unfiltered displacement, so no filter is applied here.

    Parameters
    ----------
    uplift_m : array_like, shape (n_steps, n_supports) or (n_steps,)
        Vertical displacement of the contact wire at the chosen supports (steady arms) relative to its static
        position, in m, positive upwards. Pass only the columns of the supports to evaluate (e.g. those of
        the central spans); a 1-D array is one support.
    window_mask : array_like of bool, shape (n_steps,), or tuple of (int, int)
        Time steps to evaluate: a boolean mask or a half-open ``(start_index, stop_index)`` pair.

    Returns
    -------
    float
        ``1000 * max(uplift_m[window_mask, :])`` in mm.

    Raises
    ------
    ValueError
        If the array is not 1-D or 2-D, has no support, contains NaN, or the window is empty or malformed.
    """
    uplift = np.asarray(uplift_m, dtype=np.float64)
    if uplift.ndim == 1:
        uplift = uplift[:, np.newaxis]
    if uplift.ndim != 2 or uplift.shape[1] == 0:
        raise ValueError(
            f"uplift_m must have shape (n_steps, n_supports) with n_supports >= 1, got shape "
            f"{np.shape(uplift_m)}"
        )
    mask = _window_mask(window_mask, uplift.shape[0])
    if not np.any(mask):
        raise ValueError("the evaluation window is empty: it selects no time step of uplift_m")
    selected = uplift[mask]
    if not np.all(np.isfinite(selected)):
        raise ValueError("uplift_m contains NaN or infinite values inside the evaluation window")
    return 1000.0 * float(np.max(selected))


@dataclass(frozen=True)
class SupportZoneStatistics:
    """The raw contact force in the stretches before the supports against the force inside the spans.

    Attributes
    ----------
    before_m : float
        Length of each stretch before a support (m).
    n_samples, n_inside : int
        Window samples in the stretches before supports, and farther than ``before_m`` from every support.
    raw_std_N, raw_max_N : float
        Standard deviation (ddof = 0) and largest value of the raw force before the supports (N).
    contact_loss_percent : float
        Share of those samples with a raw force <= 0 (%).
    inside_raw_std_N : float
        Standard deviation of the raw force inside the spans (N).
    """

    before_m: float
    n_samples: int
    n_inside: int
    raw_std_N: float
    raw_max_N: float
    contact_loss_percent: float
    inside_raw_std_N: float

    def as_dict(self) -> dict[str, float | int]:
        """Flat, JSON-ready, keys prefixed ``support_zone_`` (``inside_span_raw_std_N`` for the spans)."""
        return {"support_zone_before_m": self.before_m, "support_zone_n_samples": self.n_samples,
                "support_zone_raw_std_N": self.raw_std_N, "support_zone_raw_max_N": self.raw_max_N,
                "support_zone_contact_loss_percent": self.contact_loss_percent,
                "inside_span_raw_std_N": self.inside_raw_std_N}


def support_zone_statistics(force_N: ArrayLike, position_m: ArrayLike, support_x_m: ArrayLike, window: Window,
                            *, before_m: float = 5.0) -> SupportZoneStatistics | None:
    """The raw force over the last ``before_m`` metres before every support against the rest of the window.

    A sample at ``x`` is before a support at ``x_s`` when ``x_s - before_m <= x < x_s``; it is inside the
    spans when it is farther than ``before_m`` from every support (on either side).

    Parameters
    ----------
    force_N, position_m : array_like, shape (n,)
        Raw contact force (N) and the pantograph's position along the track (m) at every sample.
    support_x_m : array_like, shape (n_sup,)
        Support positions (m).
    window : array_like of bool, shape (n,), or tuple of (int, int)
        Evaluation window, as for :func:`contact_force_statistics`.
    before_m : float, optional
        Length of the stretch before each support (m), > 0.

    Returns
    -------
    SupportZoneStatistics or None
        None when fewer than two window samples lie before a support or inside the spans.
    """
    if not before_m > 0.0:
        raise ValueError(f"before_m must be > 0 m, got {before_m!r}")
    raw = np.asarray(force_N, dtype=np.float64)
    x = np.asarray(position_m, dtype=np.float64)
    if x.shape != raw.shape or raw.ndim != 1:
        raise ValueError(f"force_N and position_m must have one shape (n,), got {raw.shape} and {x.shape}")
    mask = _window_mask(window, raw.size)
    sup = np.asarray(support_x_m, dtype=np.float64).reshape(-1)
    if sup.size == 0:
        return None
    ahead = sup[None, :] - x[:, None]  # distance to each support ahead (> 0) or behind (< 0)
    before = mask & np.any((ahead > 0.0) & (ahead <= before_m), axis=1)
    inside = mask & (np.min(np.abs(ahead), axis=1) > before_m)
    if np.count_nonzero(before) < 2 or np.count_nonzero(inside) < 2:  # a spread needs two samples
        return None
    zone = raw[before]
    return SupportZoneStatistics(
        before_m=float(before_m), n_samples=int(zone.size), n_inside=int(np.count_nonzero(inside)),
        raw_std_N=float(np.std(zone)), raw_max_N=float(np.max(zone)),
        contact_loss_percent=100.0 * int(np.count_nonzero(zone <= 0.0)) / zone.size,
        inside_raw_std_N=float(np.std(raw[inside])))
