"""Scores of a run: RMSE per task axis, settling time into a band, peak torque.

The one metrics module of the package: the CLI, the reproduction and every study use these.
"""

from __future__ import annotations

import numpy as np


def rmse(e: np.ndarray) -> np.ndarray:
    """Root-mean-square of each row of e (axes x samples) over uniformly spaced samples; NaN
    for a window with no samples (a run that ended before it)."""
    if e.shape[1] == 0:
        return np.full(e.shape[0], np.nan)
    return np.sqrt(np.mean(np.square(e), axis=1))


def rmse_after(t: np.ndarray, e: np.ndarray, t0: float) -> np.ndarray:
    """RMSE per axis over the samples with t >= t0 (NaN when the run ends before t0)."""
    window = e[:, t >= t0]
    return rmse(window) if window.shape[1] else np.full(e.shape[0], np.nan)


def fast_part(signal: np.ndarray, window: int = 21) -> np.ndarray:
    """Each row of `signal` (axes x samples) less its centred moving average over `window`
    samples (odd), the ends padded with their own values so a steady signal has no fast part:
    the switching a sliding mode adds above the motion (docs/stability.md)."""
    half = window // 2
    kernel = np.ones(window) / window
    return signal - np.vstack([np.convolve(np.pad(row, half, mode="edge"), kernel, mode="valid") for row in signal])


def _floats(values: np.ndarray) -> list[float | None]:
    """JSON-ready list; NaN (no samples) becomes None."""
    return [None if np.isnan(v) else float(v) for v in values]


def settling_time(t: np.ndarray, e: np.ndarray, band: float, t_end: float | None = None) -> float | None:
    """First time after which max_i |e_i| stays <= band until t_end (default: the last sample).

    Returns None when the error is still outside the band at t_end (or there are no samples).
    """
    if t.size == 0:
        return None
    mask = t <= (t[-1] if t_end is None else t_end)
    tt, err = t[mask], np.max(np.abs(e[:, mask]), axis=0)
    outside = np.nonzero(err > band)[0]
    if outside.size == 0:
        return float(tt[0])
    last = outside[-1]
    if last == tt.size - 1:
        return None
    return float(tt[last + 1])


def peak_abs(values: np.ndarray) -> list[float]:
    """max |value| per row (e.g. per joint torque); NaN per row when there are no samples."""
    if values.shape[1] == 0:
        return [float("nan")] * values.shape[0]
    return [float(v) for v in np.max(np.abs(values), axis=1)]


def saturated_fraction(commanded: np.ndarray, limit) -> list[float]:
    """Per joint, the fraction of the samples of `commanded` (joints x samples) beyond +-limit:
    the share of the run that actuators limited to `limit` spend saturated."""
    if commanded.shape[1] == 0:
        return [0.0] * commanded.shape[0]
    over = np.abs(commanded) > np.asarray(limit, dtype=float)[:, None]
    return [float(v) for v in np.mean(over, axis=1)]


def peak_ratio(values: np.ndarray, limit) -> list[float | None]:
    """Per row, max_t |value| / limit (None where the limit is infinite: no limit; NaN
    peaks when there are no samples)."""
    peaks = peak_abs(values)
    return [None if not np.isfinite(l) else p / float(l) for p, l in zip(peaks, limit)]


def tracking_summary(t: np.ndarray, e: np.ndarray, tau: np.ndarray, *, band: float,
                     window_start: float, settle_until: float | None) -> dict:
    """The standard scores of a run, as plain floats for JSON.

    rmse: whole run; rmse_after_1s: from t = 1 s; rmse_windowed: from `window_start`;
    settling_time: into `band`, before `settle_until` (the human push); max_abs_tau: per joint.
    """
    return {
        "rmse": _floats(rmse(e)),
        "rmse_after_1s": _floats(rmse_after(t, e, 1.0)),
        "rmse_window_start": float(window_start),
        "rmse_windowed": _floats(rmse_after(t, e, window_start)),
        "settling_band": float(band),
        "settling_time": settling_time(t, e, band, settle_until),
        "max_abs_tau": peak_abs(tau),
    }
