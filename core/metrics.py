"""Servo performance figures as the paper reports them (Tables 1 and 2), from a run's log.

Definitions (paper, "Evaluation of 3-D Shape Control"):
- task space: the end effector's (last section's) feature; configuration space: all sections'
  features stacked. px = image-plane distance (L2 of the stacked (u, v) errors); mm = depth
  difference (L2 of the stacked Z errors).
- steady state: the mean over the last `window_s` seconds of the run.
- error norm for the transient: the stacked pixel error of all sections.
- rise time: from the first time the norm is below 90 % to the first time it is below 10 % of its
  initial value (stringent), 80 % to 20 % (relaxed).
- settling time: the time after which the norm stays below 5 % (stringent) or 10 % (relaxed) of
  its initial value.
- overshoot: the largest excursion of any image coordinate past its reference, against the
  direction it started from, as a percentage of that coordinate's initial error (coordinates that
  started within 5 px are ignored).
A time that never occurred is None.
"""

from __future__ import annotations

import numpy as np


def error_norms(features, reference):
    """features (K, N, 3) [u, v, log Z] and reference (N, 3) -> dict of (K,) series.

    task_px, task_mm: last section; config_px, config_mm: all sections stacked."""
    f = np.asarray(features, float)
    ref = np.asarray(reference, float)
    duv = f[..., :2] - ref[..., :2]
    dz_mm = (np.exp(f[..., 2]) - np.exp(ref[..., 2])) * 1e3
    return {
        "task_px": np.linalg.norm(duv[:, -1], axis=-1),
        "task_mm": np.abs(dz_mm[:, -1]),
        "config_px": np.linalg.norm(duv.reshape(len(f), -1), axis=-1),
        "config_mm": np.linalg.norm(dz_mm, axis=-1),
    }


def first_time_below(t, norm, level):
    """First time at which norm <= level, or None."""
    idx = np.flatnonzero(np.asarray(norm) <= level)
    return float(t[idx[0]] - t[0]) if idx.size else None


def rise_time(t, norm, high: float, low: float):
    """Time from the norm first falling to high * initial to first falling to low * initial."""
    t = np.asarray(t, float)
    norm = np.asarray(norm, float)
    e0 = norm[0]
    if not e0 > 0:
        return None
    t_high = first_time_below(t, norm, high * e0)
    t_low = first_time_below(t, norm, low * e0)
    if t_high is None or t_low is None:
        return None
    return t_low - t_high


def settling_time(t, norm, fraction: float):
    """Time (from the start) after which the norm stays at or below fraction * initial."""
    t = np.asarray(t, float)
    norm = np.asarray(norm, float)
    e0 = norm[0]
    if not e0 > 0:
        return 0.0
    above = np.flatnonzero(norm > fraction * e0)
    if above.size == 0:
        return 0.0
    last = above[-1]
    if last == len(norm) - 1:
        return None
    return float(t[last + 1] - t[0])


def overshoot_percent(features, reference, min_initial_px: float = 5.0) -> float:
    f = np.asarray(features, float)[..., :2]
    err = f - np.asarray(reference, float)[..., :2]
    e0 = err[0]
    worst = 0.0
    for idx in np.ndindex(e0.shape):
        if abs(e0[idx]) < min_initial_px:
            continue
        series = err[(slice(None),) + idx] * np.sign(e0[idx])
        worst = max(worst, float(-series.min()) / abs(e0[idx]) * 100.0)
    return worst


def servo_metrics(t, features, reference, window_s: float = 2.0) -> dict:
    """The metrics.json figures that come from the image (no ground truth here)."""
    t = np.asarray(t, float)
    norms = error_norms(features, reference)
    tail = t >= t[-1] - window_s + 1e-9
    steady = {k: float(np.mean(v[tail])) for k, v in norms.items()}
    cfg = norms["config_px"]
    relaxed_settle = settling_time(t, cfg, 0.10)
    return {
        "converged": relaxed_settle is not None,
        "steady_state": steady,
        "rise_time_s": {"stringent": rise_time(t, cfg, 0.9, 0.1),
                        "relaxed": rise_time(t, cfg, 0.8, 0.2)},
        "settling_time_s": {"stringent": settling_time(t, cfg, 0.05),
                            "relaxed": relaxed_settle},
        "overshoot_percent": overshoot_percent(features, reference),
    }
