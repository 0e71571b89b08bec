"""Gutenberg-Richter statistics of an AE catalogue (spec: acoustic-emission.md, Catalogue statistics).

log10 N(>= M) = a - b M. b by the maximum-likelihood estimate of Aki and Utsu,
b = log10(e) / (mean(M) - (Mc - dM/2)) over the events with M >= Mc, Mc by maximum curvature
(the centre of the fullest histogram bin), with the standard error of Shi and Bolt,
sigma_b = 2.30 b^2 sqrt(sum (M - mean M)^2 / (n (n - 1))).
"""
import math

import numpy as np

BIN = 0.1  # magnitude bin dM


def histogram(magnitudes, bin_width=BIN):
    """Bin centres and counts of finite magnitudes, bins aligned on multiples of bin_width."""
    m = magnitudes[np.isfinite(magnitudes)]
    if len(m) == 0:
        return np.zeros(0), np.zeros(0)
    lo = math.floor(m.min() / bin_width + 0.5) * bin_width
    hi = math.floor(m.max() / bin_width + 0.5) * bin_width
    centres = np.arange(lo, hi + 0.5 * bin_width, bin_width)
    index = np.clip(np.floor((m - lo) / bin_width + 0.5).astype(int), 0, len(centres) - 1)
    return centres, np.bincount(index, minlength=len(centres))


def magnitude_of_completeness(magnitudes, bin_width=BIN):
    centres, counts = histogram(magnitudes, bin_width)
    return float(centres[np.argmax(counts)]) if len(counts) else float("nan")


def b_value(magnitudes, bin_width=BIN, mc=None):
    """dict with b, sigma (Shi-Bolt), a, mc, n (events >= Mc); b NaN with fewer than 2 events."""
    m = magnitudes[np.isfinite(magnitudes)]
    if mc is None:
        mc = magnitude_of_completeness(m, bin_width)
    above = m[m >= mc - 1e-9]  # bin centres are rounded multiples of dM
    n = len(above)
    result = {"mc": mc, "n": n, "b": float("nan"), "sigma": float("nan"), "a": float("nan")}
    if n < 2:
        return result
    spread = above.mean() - (mc - 0.5 * bin_width)
    if spread <= 0:
        return result
    b = math.log10(math.e) / spread
    result["b"] = b
    result["sigma"] = 2.30 * b * b * math.sqrt(((above - above.mean()) ** 2).sum() / (n * (n - 1)))
    result["a"] = math.log10(n) + b * mc
    return result


def least_squares_b(magnitudes, mc, bin_width=BIN):
    """Second estimate: straight line through log10 N(>= M) over the bins at or above Mc."""
    centres, counts = histogram(magnitudes, bin_width)
    cumulative = counts[::-1].cumsum()[::-1]
    use = (centres >= mc - 1e-9) & (cumulative > 0)
    if use.sum() < 2:
        return float("nan")
    slope, _ = np.polyfit(centres[use], np.log10(cumulative[use]), 1)
    return -slope


def sliding_b(magnitudes, window, step):
    """b over windows of `window` events moved by `step` (events in time order): list of
    (index of the window's last event, b, sigma)."""
    out = []
    for end in range(window, len(magnitudes) + 1, step):
        r = b_value(magnitudes[end - window:end])
        out.append((end - 1, r["b"], r["sigma"]))
    return out
