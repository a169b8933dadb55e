"""Regression of forcing-term weights, shared by every primitive of the room.

Every formulation reduces imitation to the same problem: a target forcing signal F (T, n_dofs) sampled at the
phases of the demonstration, and a design matrix X (T, n_weights) of normalised basis activations. The weights of
all DoFs come out of one solve because the DoFs share the phase and therefore X.
"""

from __future__ import annotations

import numpy as np

METHODS = ("ridge", "lwr")


def discrete_basis(n_weights: int, alpha_s: float, overlap: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """Centres and widths of Gaussian bases in the phase s = exp(-alpha_s t / T).

    Centres sit at the phases of times spaced evenly over [0, T]; each width is chosen so that a basis has fallen
    to `overlap` at its neighbour's centre, which keeps the overlap uniform in time although the centres crowd
    together in phase towards s = 0.
    """
    if n_weights < 1:
        raise ValueError(f"n_weights must be a positive integer, got {n_weights}")
    if n_weights == 1:
        return np.ones(1), np.ones(1)
    centres = np.exp(-alpha_s * np.linspace(0.0, 1.0, n_weights))
    gaps = np.diff(centres)
    widths = np.empty(n_weights)
    widths[:-1] = -np.log(overlap) / gaps**2
    widths[-1] = widths[-2]
    return centres, widths


def discrete_features(s: np.ndarray, centres: np.ndarray, widths: np.ndarray) -> np.ndarray:
    """Normalised activations psi_i(s) s / sum_j psi_j(s), shape (len(s), n_weights).

    The factor s makes the forcing term vanish with the phase, so every primitive ends at its attractor.
    """
    s = np.asarray(s, dtype=float)
    psi = np.exp(-widths * (s[..., None] - centres) ** 2)
    return psi * (s / psi.sum(axis=-1))[..., None]


def rhythmic_features(phi: np.ndarray, centres: np.ndarray, width: float) -> np.ndarray:
    """Normalised von Mises activations exp(h (cos(phi - c_i) - 1)), shape (len(phi), n_weights)."""
    psi = np.exp(width * (np.cos(np.asarray(phi, dtype=float)[..., None] - centres) - 1.0))
    return psi / psi.sum(axis=-1, keepdims=True)


def fit_weights(
    X: np.ndarray,
    F: np.ndarray,
    regularization: float = 1e-10,
    method: str = "ridge",
    activations: np.ndarray | None = None,
) -> np.ndarray:
    """Weights W (n_weights, n_dofs) with X @ W ≈ F.

    ridge: minimises mean((X W - F)^2) + regularization |W|^2; the mean (not the sum) keeps the regularisation
    independent of the sampling rate of the demonstration.
    lwr: one weighted scalar regression per basis (Schaal's locally weighted regression); it needs the raw
    activations psi (T, n_weights) and uses the phase-like regressor z = X.sum(axis=1), i.e. s for discrete
    primitives and 1 for rhythmic ones.
    """
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    if not np.isfinite(regularization) or regularization < 0:
        raise ValueError(f"regularization must be a finite number >= 0, got {regularization}")
    if method == "ridge":
        n = X.shape[0]
        gram = X.T @ X / n
        gram[np.diag_indices_from(gram)] += regularization
        return np.linalg.solve(gram, X.T @ F / n)
    if activations is None:
        raise ValueError("activations are required for method='lwr'")
    z = X.sum(axis=1)
    numerator = activations.T @ (z[:, None] * F)
    denominator = activations.T @ z**2 + regularization + 1e-300
    return numerator / denominator[:, None]
