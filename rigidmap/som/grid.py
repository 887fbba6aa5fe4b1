"""Quaternion SOM: the 25×25-grid self-organising map baseline of the same line of work.

Same usage interface as :class:`rigidmap.som.RigidMap` (respond, distance, threshold, is_valid,
correct, save/load — shared code in :class:`rigidmap.som.base.QuaternionMap`); only training
differs: the winner of each step is the node whose **weight** is nearest the pattern (it moves as
the map learns), and the neighbourhood is a Gaussian over **grid** coordinates.
"""

from __future__ import annotations

from typing import Any, ClassVar, Self

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rigidmap import quaternion as quat
from rigidmap.som import kernels
from rigidmap.som.base import QuaternionMap

__all__ = ["QuaternionSOM"]

Array = NDArray[np.float64]


class QuaternionSOM(QuaternionMap):
    """Self-organising map of unit quaternions on a rectangular grid.

    Training: for each epoch ``t`` and each pattern ``x`` (seeded shuffled order) the winner is
    ``c = argmin_i E(x, w_i)`` (rotation angle, antipodal-aware) and every node moves
    ``w_i ← slerp(w_i, x, λ(t)·h_ci(t))``, ``h_ci = exp(−|g_c − g_i|² / (φ·σ(t)²))`` over grid
    coordinates ``g``; ``λ(t) = λ0·e^(−kλ·t)``, ``σ(t) = σ0·e^(−kσ·t)``. Stops when no usage winner
    changed over an epoch, or after ``max_epochs``.

    Parameters
    ----------
    rows, cols : int
        Grid size (default 25 × 25 = 625 nodes, as in the baseline).
    max_epochs : int
        Epoch limit. Default 30.
    learning_rate, learning_decay : float
        ``λ0`` in (0, 1] and ``kλ`` ≥ 0. Defaults 0.5 and 0.13, as :class:`RigidMap`.
    sigma : float, optional
        ``σ0`` in grid units; default ``max(rows, cols) / 2`` (the first neighbourhood spans the
        grid).
    sigma_decay : float
        ``kσ`` ≥ 0. Default 0.11: σ falls from 12.5 to ≈ 0.5 grid cells by epoch 30.
    phi : float
        ``φ`` > 0. Default 2.
    init : {"random"}
        Seeded random unit quaternions in the hemisphere of the data.
    threshold_quantile, smooth, truncation, seed
        As for :class:`RigidMap`.

    Attributes
    ----------
    grid_ : ndarray, shape (N, 2)
        (row, column) of each node.
    weights_, pole_, threshold_, history_, n_epochs_, converged_
        As for :class:`RigidMap`.
    """

    _ARRAYS: ClassVar[tuple[str, ...]] = ("grid_", "weights_", "pole_")

    grid_: Array

    def __init__(
        self,
        *,
        rows: int = 25,
        cols: int = 25,
        max_epochs: int = 30,
        learning_rate: float = 0.5,
        learning_decay: float = 0.13,
        sigma: float | None = None,
        sigma_decay: float = 0.11,
        phi: float = 2.0,
        init: str = "random",
        threshold_quantile: float = 1.0,
        smooth: int = 0,
        truncation: float = 1e-8,
        seed: int = 0,
    ) -> None:
        super().__init__(smooth=smooth, threshold_quantile=threshold_quantile)
        for name, value in (("rows", rows), ("cols", cols)):
            if int(value) != value or value < 1:
                raise ValueError(f"Expected `{name}` to be a positive integer, got {value!r}.")
        sigma = max(rows, cols) / 2.0 if sigma is None else sigma
        self.rows = int(rows)
        self.cols = int(cols)
        self._check_schedule(
            max_epochs=max_epochs,
            learning_rate=learning_rate,
            learning_decay=learning_decay,
            sigma=sigma,
            sigma_decay=sigma_decay,
            phi=phi,
            init=init,
            inits=("random",),
            truncation=truncation,
            seed=seed,
        )

    def get_params(self) -> dict[str, Any]:
        return {
            "rows": self.rows,
            "cols": self.cols,
            **self._schedule_params(),
        }

    def fit(self, patterns: ArrayLike) -> Self:
        """Train on valid patterns, shape (n, 4), n ≥ 1 (any sign). Returns self."""
        x = self._check_patterns(patterns)
        rng = np.random.default_rng(self.seed)
        self.pole_ = quat.mean(x)
        x = np.ascontiguousarray(quat.align_hemisphere(x, self.pole_))
        r, c = np.divmod(np.arange(self.rows * self.cols), self.cols)
        self.grid_ = np.stack([r, c], axis=1).astype(np.float64)
        grid_t = np.ascontiguousarray(self.grid_.T)
        w_t = np.ascontiguousarray(
            quat.align_hemisphere(quat.random(self.rows * self.cols, seed=rng), self.pole_).T
        )
        usage, _ = self._usage(np.ascontiguousarray(w_t.T), x)

        def run_epoch(order: NDArray[np.int64], lam: float, width: float) -> None:
            kernels.som_epoch(w_t, grid_t, x[order], lam, width, self.truncation)

        self._train_epochs(x, w_t, usage, rng, run_epoch)
        self.weights_ = np.ascontiguousarray(quat.align_hemisphere(w_t.T, self.pole_))
        self._finish_fit(x)
        return self
