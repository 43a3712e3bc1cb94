"""Reduced rank extrapolation (RRE) of a linearly converging fixed-point iteration: the limit of the x–z
channel's relaxed SIMPLE iterates from a few snapshots (``channel.ChannelSolve``).

Why: with U relaxation 0.7 (0.8 and 0.9 do not converge over the bump) the channel's SIMPLE iteration contracts
its slowest modes (the x-uniform vertical profile) by only ~0.9996 per iteration, so 6000 iterations leave
~1e-2 u* (measured on the bump example). Near the fixed point the iteration is linear, x_{j+1} = G x_j + b, and
the error lies in a few slow eigenmodes of G, so a short window of snapshots determines the limit.

RRE (Sidi, Ford & Smith 1986; Jbilou & Sadok 2000): snapshots x_0 … x_{m+1}, differences u_j = x_{j+1} − x_j;
the limit estimate s = Σ γ_j x_j (j = 0 … m) with γ minimising |Σ γ_j u_j|₂ subject to Σ γ_j = 1, i.e.
equivalently γ = G⁻¹1 / (1ᵀG⁻¹1), G_ij = u_i · u_j. Exact when the error of x_0 lies in m eigenmodes.
"""
from __future__ import annotations

import numpy as np


def rre_limit(snapshots) -> np.ndarray:
    """The RRE limit of the iterates ``snapshots`` (a sequence of equal-shape arrays, oldest first, >= 3).

    The constrained least-squares problem is solved as an unconstrained one (γ = e_m + Σ β_j (e_j − e_m),
    j < m) by numpy's SVD least squares, not through the Gram matrix: the differences of slowly converging
    iterates are nearly parallel, and forming G squares their condition number.
    """
    X = np.array([np.asarray(s, dtype=np.float64).ravel() for s in snapshots])
    if X.shape[0] < 3:
        raise ValueError("RRE needs at least 3 snapshots")
    D = np.diff(X, axis=0).T                   # (n, m + 1): u_0 … u_m
    if not np.any(D):                          # already a fixed point
        return X[-1].reshape(np.shape(snapshots[0]))
    beta = np.linalg.lstsq(D[:, :-1] - D[:, -1:], -D[:, -1], rcond=None)[0]
    gamma = np.append(beta, 1.0 - beta.sum())
    return (gamma @ X[:-1]).reshape(np.shape(snapshots[0]))
