"""Episodic Natural Actor-Critic with Gaussian exploration on the parameters (Peters & Schaal 2008).

One decision per episode: the parameters θ are explored as θ + ε, ε ~ N(0, σ² I), and the episode's return R
is regressed on the log-likelihood gradient ψ = ∇_θ log N(θ + ε | θ, σ² I) = ε / σ² with a baseline J:
R_e = ψ_eᵀ w + J. The Fisher matrix cancels in that regression, so w is the natural gradient. After each batch
of episodes θ moves along w by a step of `step` exploration σ (the step length does not depend on the
returns' scale).

Credit by contribution (Franchi et al.): θ may be split into blocks (one per primitive of a mixture), each with
its own return per episode (the primitive's share of the reward, R_i = R γ_i / Σ γ_j); each block is then
regressed on its own returns and its own ψ. Without blocks, one return per episode and one regression.

The same ask/tell interface as `PoWER`, with the whole state (random generator included) in `state()` for a
checkpoint that resumes to the run it would have been.
"""

from __future__ import annotations

import json

import numpy as np


class EpisodicNAC:
    def __init__(self, theta0: np.ndarray, sigma: float, batch: int, blocks: int = 1, step: float = 1.0,
                 ridge: float = 1e-6, rng: np.random.Generator | None = None):
        theta0 = np.asarray(theta0, dtype=float).ravel()
        if theta0.size % blocks:
            raise ValueError(f"{theta0.size} parameters do not split into {blocks} equal blocks")
        if not sigma > 0 or batch < 2 or not step > 0:
            raise ValueError(f"sigma and step must be positive and the batch at least 2, got {sigma}, {step}, "
                             f"{batch}")
        self.theta = theta0.copy()
        self.sigma, self.batch, self.blocks, self.step, self.ridge = float(sigma), int(batch), blocks, step, ridge
        self.rng = rng or np.random.default_rng()
        self.updates = 0
        self._eps: list[np.ndarray] = []
        self._returns: list[np.ndarray] = []

    def ask(self) -> np.ndarray:
        return self.theta + self.sigma * self.rng.standard_normal(self.theta.size)

    def tell(self, theta: np.ndarray, value: float | np.ndarray) -> None:
        """The return of the episode played with `theta` (one per block with blocks); after `batch` of them the
        parameters move along the natural gradient."""
        returns = np.atleast_1d(np.asarray(value, dtype=float))
        if returns.size not in (1, self.blocks):
            raise ValueError(f"expected 1 or {self.blocks} returns, got {returns.size}")
        self._eps.append(np.asarray(theta, float) - self.theta)
        self._returns.append(np.broadcast_to(returns, (self.blocks,)).copy())
        if len(self._eps) >= self.batch:
            self._update()

    def natural_gradient(self, eps: np.ndarray, returns: np.ndarray) -> np.ndarray:
        """w of R = ψᵀ w + J, block by block: eps (episodes, parameters), returns (episodes, blocks)."""
        n_episodes = eps.shape[0]
        size = eps.shape[1] // self.blocks
        w = np.empty(eps.shape[1])
        for b in range(self.blocks):
            psi = eps[:, b * size:(b + 1) * size] / self.sigma**2
            design = np.hstack([psi, np.ones((n_episodes, 1))])
            gram = design.T @ design + self.ridge * np.eye(size + 1)
            w[b * size:(b + 1) * size] = np.linalg.solve(gram, design.T @ returns[:, b])[:size]
        return w

    def _update(self) -> None:
        w = self.natural_gradient(np.array(self._eps), np.array(self._returns))
        norm = float(np.linalg.norm(w))
        if norm > 0:
            self.theta = self.theta + self.step * self.sigma * w / norm
        self.updates += 1
        self._eps, self._returns = [], []

    # checkpoints
    def state(self) -> dict:
        pending = np.array(self._eps).reshape(-1, self.theta.size)
        return {"theta": self.theta, "updates": self.updates, "pending_eps": pending,
                "pending_returns": np.array(self._returns).reshape(-1, self.blocks),
                "rng": json.dumps(self.rng.bit_generator.state)}

    def restore(self, state: dict) -> None:
        """Continue from `state()`: the same episodes follow as after the run that saved it."""
        self.theta = np.asarray(state["theta"], float).copy()
        self.updates = int(state["updates"])
        self._eps = list(np.asarray(state["pending_eps"], float))
        self._returns = list(np.asarray(state["pending_returns"], float))
        self.rng.bit_generator.state = json.loads(str(state["rng"]))
