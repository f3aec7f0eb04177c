"""The statistics of the figures: 95 % intervals of means and of shares (no ROS).

Means get the Student t interval (quantiles by degrees of freedom, the normal beyond 30);
shares of successes the Wilson score interval, which stays inside [0, 1] and is not empty at
0 or n successes.
"""

import math

import numpy as np


# Two-sided 95 % Student t quantiles by degrees of freedom (1..30); beyond, the normal 1.96.
_T95 = (12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179,
        2.160, 2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064,
        2.060, 2.056, 2.052, 2.048, 2.045, 2.042)
Z95 = 1.959963984540054   # two-sided 95 % normal quantile


def mean_ci(values):
    """Return (mean, half-width of the 95 % confidence interval) of ``values``."""
    values = np.asarray([v for v in values if v is not None and math.isfinite(v)], float)
    if len(values) == 0:
        return None, None
    if len(values) == 1:
        return float(values[0]), 0.0
    df = len(values) - 1
    t = _T95[df - 1] if df <= len(_T95) else 1.96
    return float(values.mean()), float(t * values.std(ddof=1) / math.sqrt(len(values)))


def wilson_interval(successes, n, z=Z95):
    """Return the 95 % Wilson score interval (low, high) of ``successes`` of ``n`` trials.

    ``(None, None)`` when ``n`` is 0. 0 of 10 -> (0, 0.278); 10 of 10 -> (0.722, 1).
    """
    if n < 1:
        return None, None
    p = successes / n
    z2 = z * z
    denominator = 1.0 + z2 / n
    centre = (p + z2 / (2 * n)) / denominator
    half = z * math.sqrt(p * (1.0 - p) / n + z2 / (4 * n * n)) / denominator
    low = 0.0 if successes == 0 else max(0.0, centre - half)
    high = 1.0 if successes == n else min(1.0, centre + half)
    return low, high


def share(flags):
    """Return the share of true ``flags`` (0/1) with its 95 % Wilson interval."""
    flags = [int(f) for f in flags]
    k, n = sum(flags), len(flags)
    return {'share': k / n if n else None, 'successes': k, 'n': n,
            'wilson95': list(wilson_interval(k, n))}
