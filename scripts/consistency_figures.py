"""Figures of the consistency check (core/include/surgnav/core/consistency.h) for the bump demo and the false-alarm run:
the chi-square tail with 6 degrees of freedom, the smallest detectable change of a check, alarm episodes.

Units: m, rad. Covariances are 6x6 over [dx dy dz drx dry drz] in frame_a (the message convention).
"""
import math

import numpy as np

# Eigenvalues of a covariance at or below this fraction of its largest are null (consistency.h's rule).
RANK_TOLERANCE = 1e-12


def chi2_sf6(x):
    """P(chi2(6) > x): for 6 degrees of freedom the tail is exp(-x/2) (1 + x/2 + x^2/8)."""
    if x <= 0:
        return 1.0
    h = 0.5 * x
    return math.exp(-h) * (1.0 + h + 0.5 * h * h)


def chi2inv6(confidence):
    """The x with P(chi2(6) <= x) = confidence (bisection of chi2_sf6; chi2inv(0.999, 6) = 22.458)."""
    lo, hi = 0.0, 200.0
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        if chi2_sf6(mid) > 1.0 - confidence:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def information(C, u):
    """u^T C^+ u with the pseudo-inverse of the symmetric PSD C (inf when u leaves its range)."""
    C = 0.5 * (np.asarray(C, float) + np.asarray(C, float).T)
    values, vectors = np.linalg.eigh(C)
    cut = RANK_TOLERANCE * max(values.max(), 0.0)
    w = vectors.T @ np.asarray(u, float)
    q = 0.0
    for lam, wi in zip(values, w):
        if lam > cut:
            q += wi * wi / lam
        elif abs(wi) > 1e-9:
            return math.inf
    return q


def smallest_detectable(C, direction, threshold):
    """The smallest s > 0 with d2(s u) = threshold for u = direction / |direction|: sqrt(threshold / u^T C^+ u)
    (smallestDetectableChange of consistency.h), in the units of the direction."""
    u = np.asarray(direction, float)
    u = u / np.linalg.norm(u)
    q = information(C, u)
    return 0.0 if q == math.inf else math.sqrt(threshold / q)


def covariance36(values):
    """A row-major float64[36] as a 6x6 array."""
    return np.array(values, float).reshape(6, 6)


def episodes(flags):
    """The number of runs of True in a sequence of booleans."""
    n, previous = 0, False
    for f in flags:
        if f and not previous:
            n += 1
        previous = f
    return n
