"""Rigid Maps: nodes with fixed positions on S³ whose weights learn the region of valid rotations.

:class:`RigidMap` is the method of ``DESIGN.md`` ("The method"); the quaternion SOM baseline
(:class:`rigidmap.som.QuaternionSOM`) shares the usage side — response, distance, threshold, test,
dichotomic correction, save/load — through :class:`QuaternionMap`.
"""

from __future__ import annotations

import dataclasses
import json
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, ClassVar, Self

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree

import rigidmap
from rigidmap import correction, layouts
from rigidmap import quaternion as quat

__all__ = ["FORMAT_VERSION", "QuaternionMap", "RigidMap"]

Array = NDArray[np.float64]

#: Version of the ``.npz`` layout written by :meth:`QuaternionMap.save`.
FORMAT_VERSION = 1

_METHODS = ("paper", "default")
#: Prefix of the :class:`rigidmap.boundary.LocalBoundary` arrays inside a default-mode ``.npz``.
_BOUNDARY_PREFIX = "boundary_"
_HISTORY_KEYS = ("learning_rate", "sigma", "changed", "quantization_error")


def check_quaternions(x: ArrayLike, name: str = "x") -> tuple[Array, Array]:
    """Validate an ``(n, 4)`` array; return it as float64 and normalised.

    Returns
    -------
    (raw, unit) : tuple of ndarray, shape (n, 4)
        ``raw`` is the input as float64 (no copy when it already is), ``unit`` the normalised rows.

    Raises
    ------
    ValueError
        Wrong shape, NaN/inf or zero-norm rows (the message counts them and names the first).
    """
    arr = np.asarray(x, dtype=np.float64)
    return arr, quat.as_unit_rows(arr, name)


def _chord_to_angle(d: Array) -> Array:
    """Euclidean chord between 4-vectors → rotation angle (radians): ``4·asin(d/2)``."""
    return 4.0 * np.arcsin(np.minimum(0.5 * d, 1.0))


class QuaternionMap:
    """Usage side shared by every map: response, distance, threshold test, correction, save/load.

    A subclass trains ``weights_`` (and sets ``pole_``, ``history_``, ``n_epochs_``, ``converged_``)
    in ``fit`` and then calls :meth:`_finish_fit`. The test and the correction go through
    :meth:`_test` and :meth:`_respond`, the two replaceable steps of :func:`correction.dichotomic`.
    """

    _ARRAYS: ClassVar[tuple[str, ...]] = ("weights_", "pole_")
    #: Methods this class implements (``"default"`` needs a :class:`LocalBoundary`: RigidMap only).
    _SUPPORTED: ClassVar[tuple[str, ...]] = ("paper",)

    weights_: Array
    pole_: Array
    threshold_: float
    history_: dict[str, Array]
    n_epochs_: int
    converged_: bool

    def __init__(self, *, smooth: int, threshold_quantile: float, method: str) -> None:
        if int(smooth) != smooth or smooth < 0:
            raise ValueError(f"Expected `smooth` to be a non-negative integer, got {smooth!r}.")
        if not 0.0 < threshold_quantile <= 1.0:
            raise ValueError(
                f"Expected `threshold_quantile` in (0, 1], got {threshold_quantile!r}."
            )
        if method not in type(self)._SUPPORTED:
            raise ValueError(
                f"Unknown method {method!r}; available: {', '.join(type(self)._SUPPORTED)}."
            )
        self.smooth = int(smooth)
        self.threshold_quantile = float(threshold_quantile)
        self.method = method
        self._tree: cKDTree | None = None
        self._grid: tuple | None = None

    # ------------------------------------------------------------------ parameters

    def get_params(self) -> dict[str, Any]:
        """Constructor keyword arguments of this map (JSON-serialisable)."""
        raise NotImplementedError

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.get_params().items())
        return f"{type(self).__name__}({args})"

    # ------------------------------------------------------------------ usage

    @property
    def n_nodes_(self) -> int:
        """Number of nodes of the fitted map."""
        self._check_fitted()
        return int(self.weights_.shape[0])

    def _check_fitted(self) -> None:
        if self._tree is None:
            raise ValueError(
                f"This {type(self).__name__} is not fitted yet; call fit(patterns) or load(path) first."
            )

    def _build_tree(self) -> None:
        w = self.weights_
        # Both signs: the Euclidean nearest of ±w is the antipodal-aware nearest rotation.
        self._points = np.ascontiguousarray(np.concatenate([w, -w]))
        self._tree = cKDTree(self._points, balanced_tree=True, compact_nodes=True)
        self._grid = None
        self._ktree = _exact_tree(w)

    def _build_grid(self, radius: float) -> None:
        """Fixed-radius bucket grid over ±weights (numba) for :meth:`_test` ("some weight within
        the threshold", stopping at the first one found).

        ``radius`` is set just above the largest training distance, which makes the test a grid
        lookup for every query. Nearest-weight searches do not use it: on maps whose weights are
        bunched far tighter than the radius one cell lists the whole map (measured on the CMU
        model: 1,700-2,000 points per cell for most joints, 4-7 µs per query), so they go to the
        k-d tree of :func:`_exact_tree`, whose distances are computed the same way.
        """
        from rigidmap import _kernels

        radius = float(radius)
        g = int(min(32, max(1, np.ceil(4.0 / radius))))  # cells of side ≈ radius / 2
        cell = 2.0 / g
        offsets, items = _kernels.grid_build(self._points, g, cell, radius)
        self._grid = (offsets, items, g, cell, radius)

    def _nearest(self, xn: Array, k: int = 1) -> tuple[Array, NDArray[np.int64]]:
        """Chord distance(s) to, and node index(es) of, the nearest weight(s) (sign-aware)."""
        assert self._tree is not None
        n_nodes = self.weights_.shape[0]
        if k == 1:
            # Exact nearest by the numba k-d tree (adapts to bunched weights, where the bucket
            # grid lists the whole map in one cell); distances bit-identical to the grid's test.
            from rigidmap import _kernels

            idx, d = _kernels.tree_nearest(np.ascontiguousarray(xn), *self._ktree)
            return d, idx % n_nodes
        d, idx = self._tree.query(xn, k=k, workers=1)
        return d, idx % n_nodes

    def _respond(self, xn: Array, smooth: int | None = None) -> Array:
        """Response to unit quaternions ``xn``, sign-aligned to ``xn`` (no validation)."""
        m = min(self.smooth if smooth is None else int(smooth), self.weights_.shape[0])
        if m <= 1:
            _, idx = self._nearest(xn)
            return quat.align_hemisphere(self.weights_[idx], xn)
        d, idx = self._nearest(xn, k=m)
        w = quat.align_hemisphere(self.weights_[idx], xn[:, None, :])
        inv = 1.0 / np.maximum(d, 1e-12)
        blend = np.sum(w * (inv / inv.sum(axis=1, keepdims=True))[..., None], axis=1)
        return blend / np.linalg.norm(blend, axis=1, keepdims=True)

    def _chord_distance(self, xn: Array) -> Array:
        """Distance to the response as a chord between 4-vectors (monotone in the angle)."""
        if self.smooth <= 1:
            d, _ = self._nearest(xn)
            return d
        return quat.chord(xn, self._respond(xn))

    def _distance(self, xn: Array) -> Array:
        return _chord_to_angle(self._chord_distance(xn))

    def _test(self, xn: Array) -> NDArray[np.bool_]:
        """The validity test (paper mode: one global threshold); replaceable by later modes."""
        if self.smooth <= 1 and self._grid is not None:
            from rigidmap import _kernels

            offsets, items, g, cell, _ = self._grid
            return _kernels.grid_any_within(
                np.ascontiguousarray(xn), self._points, offsets, items, g, cell,
                self._chord_threshold,
            )  # fmt: skip
        return self._chord_distance(xn) <= self._chord_threshold

    def respond(self, x: ArrayLike, *, smooth: int | None = None) -> Array:
        """The map's response: the weight of the node whose weight is nearest each input.

        Parameters
        ----------
        x : array_like, shape (n, 4)
            Quaternions, any sign (normalised here).
        smooth : int, optional
            ``m > 1`` blends the ``m`` nearest weights (inverse-distance weights, sign-aligned,
            normalised: Winkler's smoothed response); default the map's ``smooth``.

        Returns
        -------
        ndarray, shape (n, 4)
            Unit quaternions, each in the hemisphere of its input.
        """
        self._check_fitted()
        _, xn = check_quaternions(x)
        return self._respond(xn, smooth)

    def distance(self, x: ArrayLike) -> Array:
        """Rotation angle (radians) between each input and :meth:`respond` of it, shape (n,)."""
        self._check_fitted()
        _, xn = check_quaternions(x)
        return self._distance(xn)

    def is_valid(self, x: ArrayLike) -> NDArray[np.bool_]:
        """``distance(x) <= threshold_``, shape (n,) bool."""
        self._check_fitted()
        _, xn = check_quaternions(x)
        return self._test(xn)

    def correct(self, x: ArrayLike, *, halvings: int = 20) -> correction.CorrectionResult:
        """Leave valid inputs as they are; move invalid ones onto the boundary of the learned region.

        Dichotomic search (paper mode) on the slerp arc from the input to its response; see
        :func:`rigidmap.correction.dichotomic`.

        Parameters
        ----------
        x : array_like, shape (n, 4)
            Quaternions, any sign.
        halvings : int
            Maximum bisection steps per invalid row.

        Returns
        -------
        CorrectionResult
            Valid rows are returned bitwise unchanged (the input values, not re-normalised).
            ``node`` holds each input's usage winner (nearest weight) when ``smooth ≤ 1``.
        """
        self._check_fitted()
        raw, xn = check_quaternions(x)
        node = None
        if self.smooth <= 1:
            chord, node = self._nearest(xn)  # one search gives the distance and the usage winner
        else:
            chord = self._chord_distance(xn)
        res = correction.dichotomic(
            xn,
            test=self._test,
            respond=self._respond,
            distance=_chord_to_angle(chord),
            halvings=halvings,
            valid=chord <= self._chord_threshold,
        )
        np.copyto(res.quaternions, raw, where=res.valid[:, None])
        return res if node is None else dataclasses.replace(res, node=node)

    def node_coverage(self, x: ArrayLike) -> float:
        """Fraction of nodes that are the usage winner (nearest weight) of at least one input."""
        self._check_fitted()
        _, xn = check_quaternions(x)
        _, idx = self._nearest(xn)
        return float(np.unique(idx).size / self.weights_.shape[0])

    def quantization_error(self, x: ArrayLike) -> float:
        """Mean rotation angle (radians) from each input to its nearest weight."""
        self._check_fitted()
        _, xn = check_quaternions(x)
        d, _ = self._nearest(xn)
        return float(np.mean(_chord_to_angle(d)))

    # ------------------------------------------------------------------ fitting helpers

    @staticmethod
    def _check_patterns(patterns: ArrayLike) -> Array:
        raw, xn = check_quaternions(patterns, "patterns")
        if raw.shape[0] == 0:
            raise ValueError("Cannot fit a map on an empty training set: `patterns` has 0 rows.")
        return xn

    def _usage(self, weights: Array, patterns: Array) -> tuple[NDArray[np.int64], Array]:
        """Usage winners (nearest weight, sign-aware) and their chord distances, during training.

        Both searches are exact. A KD-tree is fast while the weights are spread out, but degrades
        by ~50× when they are bunched together (the early epochs with a wide neighbourhood), where
        a brute-force scan (numba, cost independent of the arrangement) is used instead.
        """
        pole = self.pole_
        spread_w = np.mean(quat.chord(weights, quat.normalize(np.mean(weights, axis=0))))
        spread_x = np.mean(quat.chord(patterns, pole))
        if spread_w < 0.5 * spread_x:
            from rigidmap import _kernels

            return _kernels.nearest_by_dot(np.ascontiguousarray(weights.T), patterns)
        tree = cKDTree(np.concatenate([weights, -weights]))
        d, idx = tree.query(patterns, k=1, workers=1)
        return idx % weights.shape[0], d

    def _check_schedule(
        self,
        *,
        max_epochs: int,
        learning_rate: float,
        learning_decay: float,
        sigma: float,
        sigma_decay: float,
        phi: float,
        init: str,
        inits: tuple[str, ...],
        truncation: float,
        seed: int,
    ) -> None:
        """Validate and store the training schedule shared by every map's constructor."""
        if int(max_epochs) != max_epochs or max_epochs < 1:
            raise ValueError(f"Expected `max_epochs` to be a positive integer, got {max_epochs!r}.")
        if not 0.0 < learning_rate <= 1.0:
            raise ValueError(f"Expected `learning_rate` in (0, 1], got {learning_rate!r}.")
        for name, value in (("learning_decay", learning_decay), ("sigma_decay", sigma_decay)):
            if not value >= 0.0:
                raise ValueError(f"Expected `{name}` ≥ 0, got {value!r}.")
        for name, value in (("sigma", sigma), ("phi", phi)):
            if not value > 0.0:
                raise ValueError(f"Expected `{name}` > 0, got {value!r}.")
        if init not in inits:
            expected = " or ".join(repr(i) for i in inits)
            raise ValueError(f"Expected `init` to be {expected}, got {init!r}.")
        if not 0.0 <= truncation < 1.0:
            raise ValueError(f"Expected `truncation` in [0, 1), got {truncation!r}.")
        self.max_epochs = int(max_epochs)
        self.learning_rate = float(learning_rate)
        self.learning_decay = float(learning_decay)
        self.sigma = float(sigma)
        self.sigma_decay = float(sigma_decay)
        self.phi = float(phi)
        self.init = init
        self.truncation = float(truncation)
        self.seed = int(seed)

    def _schedule_params(self) -> dict[str, Any]:
        """The shared tail of :meth:`get_params`, in constructor order."""
        return {
            "max_epochs": self.max_epochs,
            "learning_rate": self.learning_rate,
            "learning_decay": self.learning_decay,
            "sigma": self.sigma,
            "sigma_decay": self.sigma_decay,
            "phi": self.phi,
            "init": self.init,
            "threshold_quantile": self.threshold_quantile,
            "smooth": self.smooth,
            "method": self.method,
            "truncation": self.truncation,
            "seed": self.seed,
        }

    def _train_epochs(
        self,
        x: Array,
        w_t: Array,
        usage: NDArray[np.int64],
        rng: np.random.Generator,
        run_epoch: Callable[[NDArray[np.int64], float, float], None],
    ) -> None:
        """Run the epoch loop on the (4, N) weights ``w_t`` in place.

        Each epoch draws the pattern order from ``rng``, calls
        ``run_epoch(order, λ(t), 1 / (φ·σ(t)²))`` (the kernel pass over ``x[order]``), renormalises
        the weights, counts the usage winners that changed (``usage``: the initial winners, in the
        node order of ``w_t``) and records the history; stops when none changed or after
        ``max_epochs``. Sets ``converged_``, ``n_epochs_`` and ``history_``.
        """
        lam = _schedule(self.max_epochs, self.learning_rate, self.learning_decay)
        sig = _schedule(self.max_epochs, self.sigma, self.sigma_decay)
        hist: dict[str, list[float]] = {k: [] for k in _HISTORY_KEYS}
        self.converged_ = False
        for t in range(self.max_epochs):
            order = rng.permutation(x.shape[0])
            run_epoch(order, float(lam[t]), 1.0 / (self.phi * sig[t] ** 2))
            w_t /= np.linalg.norm(w_t, axis=0, keepdims=True)
            new_usage, d = self._usage(np.ascontiguousarray(w_t.T), x)
            changed = int(np.count_nonzero(new_usage != usage))
            usage = new_usage
            hist["learning_rate"].append(float(lam[t]))
            hist["sigma"].append(float(sig[t]))
            hist["changed"].append(changed)
            hist["quantization_error"].append(float(np.mean(_chord_to_angle(d))))
            if changed == 0:
                self.converged_ = True
                break
        self.n_epochs_ = len(hist["changed"])
        self.history_ = {
            k: np.asarray(v, dtype=np.int64 if k == "changed" else np.float64)
            for k, v in hist.items()
        }

    def _finish_fit(self, patterns: Array) -> None:
        """Build the search structures and the paper's threshold from the training patterns."""
        self._build_tree()
        chord = self._chord_distance(patterns)
        if self.smooth <= 1:
            # A grid radius just above every training distance. The grid computes its distances
            # with the k-d tree's formula, so the chords above hold for its test too (and after
            # `load`, which rebuilds the same grid from the saved radius).
            self._build_grid(float(chord.max()) * (1.0 + 1e-6) + 1e-12)
        self._chord_threshold = correction.global_threshold(chord, self.threshold_quantile)
        self.threshold_ = float(_chord_to_angle(np.array(self._chord_threshold)))

    # ------------------------------------------------------------------ persistence

    def _manifest(self) -> dict[str, Any]:
        return {
            "format_version": FORMAT_VERSION,
            "class": type(self).__name__,
            "rigidmap_version": rigidmap.__version__,
            "parameters": self.get_params(),
            "threshold": self.threshold_,
            "chord_threshold": self._chord_threshold,
            "grid_radius": None if self._grid is None else self._grid[4],
            "n_epochs": self.n_epochs_,
            "converged": self.converged_,
        }

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the fitted map to one ``.npz`` file (arrays + a JSON manifest; no pickle).

        Parameters
        ----------
        path : str or path-like
            Destination; numpy appends ``.npz`` if missing.
        """
        self._check_fitted()
        arrays = {name.rstrip("_"): getattr(self, name) for name in self._ARRAYS}
        for key in _HISTORY_KEYS:
            arrays[f"history_{key}"] = np.asarray(self.history_[key])
        arrays.update(self._extra_arrays())
        arrays["manifest"] = np.array(json.dumps(self._manifest(), sort_keys=True))
        np.savez(Path(path), **arrays)

    def _extra_arrays(self) -> dict[str, np.ndarray]:
        """Arrays a subclass saves beside the weights (default: none)."""
        return {}

    def _load_extra(self, data: Any, manifest: dict[str, Any]) -> None:
        """Restore what :meth:`_extra_arrays` saved (default: nothing)."""

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> Self:
        """Read a map written by :meth:`save`.

        Raises
        ------
        ValueError
            The file is not a map of this class, or was written in another format version (the
            message names the file and both versions).
        """
        path = Path(path)
        with np.load(path, allow_pickle=False) as data:
            if "manifest" not in data.files:
                raise ValueError(f"{path}: not a rigidmap file (no manifest).")
            manifest = json.loads(str(data["manifest"]))
            version = manifest.get("format_version")
            if version != FORMAT_VERSION:
                raise ValueError(
                    f"{path}: format version {version!r} cannot be read by this rigidmap "
                    f"(reads format version {FORMAT_VERSION})."
                )
            if manifest.get("class") != cls.__name__:
                raise ValueError(
                    f"{path}: holds a {manifest.get('class')!r}, not a {cls.__name__!r} "
                    f"(format version {version}); load it with {manifest.get('class')}.load."
                )
            obj = cls(**manifest["parameters"])
            for name in cls._ARRAYS:
                setattr(obj, name, np.array(data[name.rstrip("_")], dtype=np.float64))
            obj.history_ = {key: np.array(data[f"history_{key}"]) for key in _HISTORY_KEYS}
            obj.threshold_ = float(manifest["threshold"])
            obj._chord_threshold = float(manifest["chord_threshold"])
            obj.n_epochs_ = int(manifest["n_epochs"])
            obj.converged_ = bool(manifest["converged"])
            obj._build_tree()
            if manifest.get("grid_radius") is not None:
                obj._build_grid(float(manifest["grid_radius"]))
            obj._load_extra(data, manifest)
        return obj


def _exact_tree(weights: Array, leaf: int = 16) -> tuple:
    """The arguments of :func:`rigidmap._kernels.tree_nearest` after the queries, for ``±weights``.

    The tree's bounds live in the principal frame of the weights (axes along their spread, so the
    boxes of a thin or bunched map stay tight); its distances come from ``weights`` as they are.
    Leaves of 16 measured fastest on the CMU model (4, 8 and 32 within 20 %).
    """
    from rigidmap import _kernels

    w = np.ascontiguousarray(weights, dtype=np.float64)
    _, _, vt = np.linalg.svd(w - w.mean(axis=0), full_matrices=False)
    rot = np.ascontiguousarray(vt) if vt.shape == (4, 4) else np.eye(4)
    order, *tree = _kernels.tree_build(np.ascontiguousarray(w @ rot.T), leaf)
    return (rot, w, np.ascontiguousarray(w[order]), order, *tree)


def _schedule(epochs: int, start: float, decay: float) -> Array:
    """``start·exp(−decay·t)`` for ``t = 0 … epochs − 1``."""
    return start * np.exp(-decay * np.arange(epochs, dtype=np.float64))


def _spatial_blocks(points: Array, block: int) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Order points into spatially compact blocks by recursive median splits (a k-d partition).

    Returns the permutation and the block bounds (``B + 1`` offsets into the permuted order).
    """
    order: list[NDArray[np.int64]] = []
    stack = [np.arange(points.shape[0])]
    while stack:
        idx = stack.pop()
        if idx.size <= block:
            order.append(idx)
            continue
        sub = points[idx]
        axis = int(np.argmax(sub.max(axis=0) - sub.min(axis=0)))
        half = idx.size // 2
        part = np.argpartition(sub[:, axis], half)
        # Push the upper half first so that blocks come out in a coherent order.
        stack.append(idx[part[half:]])
        stack.append(idx[part[:half]])
    sizes = np.array([o.size for o in order])
    bounds = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
    return np.concatenate(order).astype(np.int64), bounds


def _cull_bounds(positions: Array, bounds: NDArray[np.int64]) -> NDArray[np.float32]:
    """Per (node c, block b): a lower bound of the squared chord from ``p_c`` to any node of ``b``.

    Uses the triangle inequality of the antipodal-aware chord; stored as float32 rounded down so it
    stays a lower bound.
    """
    starts = bounds[:-1]
    block_of = np.repeat(np.arange(starts.size), np.diff(bounds))
    # Centre: normalised mean of the members, each sign-aligned to its block's first member
    # (any centre gives a valid bound; a central one gives a tight one).
    aligned = quat.align_hemisphere(positions, positions[starts][block_of])
    centres = np.add.reduceat(aligned, starts, axis=0)
    centres /= np.linalg.norm(centres, axis=1, keepdims=True)
    member = quat.chord(positions, centres[block_of])
    radius = np.maximum.reduceat(member, starts)
    d = np.sqrt(np.maximum(2.0 - 2.0 * np.abs(positions @ centres.T), 0.0))
    low = np.maximum(d - radius[None, :] - 1e-9, 0.0) ** 2
    return (low * (1.0 - 1e-6)).astype(np.float32)


class RigidMap(QuaternionMap):
    """Rigid Map on S³: fixed node positions, weights trained by slerp toward valid patterns.

    Training (``DESIGN.md``): for each epoch ``t`` and each pattern ``x`` in seeded shuffled order,
    the winner is the node whose **position** is nearest ``x`` (fixed, so computed once), and every
    node moves ``w_i ← slerp(w_i, x, λ(t)·h_ci(t))`` with
    ``h_ci = exp(−‖p_c − p_i‖² / (φ·σ(t)²))`` (antipodal-aware 4-D chord between positions),
    ``λ(t) = λ0·e^(−kλ·t)``, ``σ(t) = σ0·e^(−kσ·t)``. Training stops when no pattern's usage winner
    (nearest **weight**) changed over an epoch, or after ``max_epochs``.

    Parameters
    ----------
    layout : str
        Node layout, one of :data:`rigidmap.layouts.NAMES`. Default ``"superfib"`` (deterministic,
        uniform at any size).
    n_nodes : int
        Number of nodes for ``osphere``/``superfib``/``hopf`` (the fixed polytopes have their own).
        Default 2000.
    hemisphere : bool
        True (default): the layout covers only the hemisphere of the training data (centred on
        ``pole_``, the sign-robust mean of the patterns), where hemisphere-aligned data falls.
        False: the whole sphere. An antipodally closed layout (the polytopes, ``hopf``) holds
        every rotation twice on the whole sphere, so its hemisphere half has the same coverage
        with half the nodes. A whole-sphere ``superfib``/``osphere`` of N points is N distinct
        rotations already (all distances are antipodal-aware), and measures about as well as
        the hemisphere layout of the same N (``python -m rigidmap.demo``).
    max_epochs : int
        Epoch limit. Default 30.
    learning_rate : float
        ``λ0`` in (0, 1]. Default 0.5.
    learning_decay : float
        ``kλ`` ≥ 0. Default 0.13 (λ falls to ≈ 0.01 by epoch 30).
    sigma : float
        ``σ0``, in chord units on S³ (``√2`` = the largest antipodal-aware distance). Default 1.0:
        with φ = 2 the first epoch's neighbourhood reaches every node with ``h ≥ e^{-1}``, so it
        covers the data and pulls the nodes placed outside the data toward it.
    sigma_decay : float
        ``kσ`` ≥ 0. Default 0.3: σ falls below the ≈ 0.17 chord spacing of 2000 hemisphere nodes
        by epoch 6 and to 2·10⁻⁴ by epoch 29, so the later epochs only fine-tune each winner and
        training usually converges (no usage winner changes) before the limit.
    phi : float
        ``φ`` > 0, the width factor of the neighbourhood. Default 2.
    init : {"random", "positions"}
        Initial weights: seeded random unit quaternions in the hemisphere of ``pole_``, or the node
        positions.
    threshold_quantile : float
        In (0, 1]. 1 (the paper): the threshold is the largest training distance; lower values use
        that order-statistic quantile (robust to a few bad training frames).
    smooth : int
        0 or 1: the response is the nearest weight; ``m > 1``: blend the ``m`` nearest weights.
    method : {"default", "paper"}
        ``"default"`` (the default, the project's mode) or ``"paper"`` (the published method,
        selectable by name). It is the default because it is measured better on every benchmark
        of ``benchmarks/eval_accuracy.py --real --synthetic`` (figures below and in the note).
        ``"paper"``: one global threshold on the distance to the nearest weight,
        and dichotomic correction toward the response. ``"default"``: the map is trained exactly
        the same way, and a :class:`rigidmap.boundary.LocalBoundary` of the training patterns is
        fitted beside it (``boundary_``); :meth:`is_valid`, :meth:`distance` and :meth:`correct`
        use it (local hull test with the leave-out calibrated ``ε``, correction onto the local
        boundary), ``threshold_`` is its ``ε``, and :meth:`respond` / :meth:`node_coverage` stay
        the map's. Measured on the 90° free-twist cone, 6,000 patterns, 10,000 mixed inputs
        (``benchmarks/eval_accuracy.py --synthetic --seeds 1``): paper 82.4 % classification and
        26.0° mean error on invalid inputs, default 99.0 % and 2.1°.
    truncation : float
        Updates with ``λ·h < truncation`` are skipped. Nodes are grouped once into spatially
        compact blocks with precomputed lower bounds of their distance to every possible winner,
        so a whole block beyond the cut-off radius is skipped without looking at its nodes (the
        result is the same as testing every node). Each skipped update would have moved a weight by less than
        ``truncation·π`` rad of rotation, and every slerp step is non-expansive, so a trained weight
        differs from the untruncated one by at most ``truncation·π`` times the number of skipped
        updates (≤ ``truncation·π·n·epochs``; 2·10⁻³ rad for 2000 patterns × 30 epochs at the
        default 1e-8, and in practice orders of magnitude less — ``tests/test_maps.py`` measures
        it). 0 disables the truncation.
    seed : int
        Seeds the initial weights and the shuffles; the same seed gives the same map.

    Notes
    -----
    The defaults were chosen on the 90° free-twist cone of ``python -m rigidmap.demo`` (2000
    training patterns, 10,000 mixed test inputs, superfib 2000 nodes on the hemisphere), comparing
    (σ0, kσ, λ0, kλ) candidates by validity accuracy / mean error on invalid inputs (dichotomic) /
    MSE of dichotomic vs raw response:

    ==========================  ========  ==========  ===================
    σ0, kσ, λ0, kλ              accuracy  invalid °   MSE dich. / raw
    ==========================  ========  ==========  ===================
    0.3, 0.10, 0.5, 0.13        83.1 %    30.5        0.0557 / 0.0712
    0.5, 0.10, 0.5, 0.13        84.8 %    23.6        0.0286 / 0.0285
    0.8, 0.12, 0.9, 0.13        84.3 %    25.1        0.0347 / 0.0363
    1.0, 0.15, 0.5, 0.13        88.0 %    18.1        0.0162 / 0.0171
    1.0, 0.20, 0.9, 0.15        87.1 %    21.2        0.0249 / 0.0263
    1.0, 0.20, 0.5, 0.13        89.0 %    16.9        0.0142 / 0.0155
    1.0, 0.25, 0.5, 0.13        89.7 %    16.0        0.0124 / 0.0141
    1.2, 0.25, 0.5, 0.13        89.9 %    15.9        0.0127 / 0.0147
    **1.0, 0.30, 0.5, 0.13**    89.8 %    15.6        0.0117 / 0.0133
    1.0, 0.40, 0.5, 0.13        90.2 %    15.5        0.0117 / 0.0137
    ==========================  ========  ==========  ===================

    A narrow initial neighbourhood leaves the nodes placed outside the data near their random
    initial weights, where they answer invalid inputs badly; a neighbourhood covering the data
    from the first epoch fixes that. Beyond kσ ≈ 0.3 the figures plateau (about 90 % here);
    among the plateau the faster decay is also the cheaper one (fewer epochs in which every
    node moves), so it was taken. ``max_epochs=30`` ends with λ ≈ 0.01 and σ far below the node
    spacing.

    Attributes
    ----------
    positions_ : ndarray, shape (N, 4)
        Node positions (layout order).
    weights_ : ndarray, shape (N, 4)
        Trained weights, same order, in the hemisphere of ``pole_``.
    pole_ : ndarray, shape (4,)
        Sign-robust mean of the training patterns; inputs are compared sign-independently.
    threshold_ : float
        Validity threshold, radians of rotation.
    history_ : dict of ndarray, shape (n_epochs_,)
        ``"learning_rate"``, ``"sigma"``, ``"changed"`` (usage winners changed by the epoch),
        ``"quantization_error"`` (mean angle pattern → nearest weight after the epoch, radians).
    n_epochs_ : int
    converged_ : bool
        True when training stopped because no usage winner changed.
    n_updates_ : int
        Node updates applied during training (after truncation).
    timing_ : dict of float
        Wall seconds of the last ``fit``: ``"setup"`` (layout, blocks, winners), ``"kernel"`` (the
        epochs' updates), ``"bookkeeping"`` (usage winners, history, threshold), ``"total"``; and
        ``"kernel_cpu"``, the CPU seconds of the kernel summed over its threads.
    """

    _ARRAYS: ClassVar[tuple[str, ...]] = ("positions_", "weights_", "pole_")
    _SUPPORTED: ClassVar[tuple[str, ...]] = _METHODS
    _BLOCK = 64
    boundary_: Any = None

    positions_: Array

    def __init__(
        self,
        *,
        layout: str = "superfib",
        n_nodes: int = 2000,
        hemisphere: bool = True,
        max_epochs: int = 30,
        learning_rate: float = 0.5,
        learning_decay: float = 0.13,
        sigma: float = 1.0,
        sigma_decay: float = 0.3,
        phi: float = 2.0,
        init: str = "random",
        threshold_quantile: float = 1.0,
        smooth: int = 0,
        method: str = "default",
        truncation: float = 1e-8,
        seed: int = 0,
    ) -> None:
        super().__init__(smooth=smooth, threshold_quantile=threshold_quantile, method=method)
        if layout not in layouts.NAMES:
            raise ValueError(f"Unknown layout {layout!r}; available: {', '.join(layouts.NAMES)}.")
        if int(n_nodes) != n_nodes or n_nodes < 1:
            raise ValueError(f"Expected `n_nodes` to be a positive integer, got {n_nodes!r}.")
        self.layout = layout
        self.n_nodes = int(n_nodes)
        self.hemisphere = bool(hemisphere)
        self._check_schedule(
            max_epochs=max_epochs,
            learning_rate=learning_rate,
            learning_decay=learning_decay,
            sigma=sigma,
            sigma_decay=sigma_decay,
            phi=phi,
            init=init,
            inits=("random", "positions"),
            truncation=truncation,
            seed=seed,
        )

    def get_params(self) -> dict[str, Any]:
        return {
            "layout": self.layout,
            "n_nodes": self.n_nodes,
            "hemisphere": self.hemisphere,
            **self._schedule_params(),
        }

    def _layout(self) -> Array:
        fixed = self.layout in ("600cell", "120cell", "union720", "rectified600")
        return layouts.get(
            self.layout,
            None if fixed else self.n_nodes,
            hemisphere=self.hemisphere,
            pole=self.pole_ if self.hemisphere else None,
            seed=self.seed,
        )

    def fit(
        self,
        patterns: ArrayLike,
        *,
        groups: ArrayLike | None = None,
        times: ArrayLike | None = None,
    ) -> Self:
        """Train on valid patterns.

        Parameters
        ----------
        patterns : array_like, shape (n, 4)
            Valid rotations (any sign; they are aligned to the hemisphere of their mean), n ≥ 1
            (n ≥ 2 for ``method="default"``).
        groups, times : array_like, shape (n,), optional
            Default mode only: take id and frame time (seconds) of each pattern, passed to
            :meth:`rigidmap.boundary.LocalBoundary.fit` so its calibration leaves out blocks of
            ±0.5 s of the same take (neighbouring frames are near-duplicates). Ignored by the
            paper's mode (the map itself is trained the same way either way).

        Returns
        -------
        self
        """
        from rigidmap import _kernels

        t_start = time.perf_counter()
        x = self._check_patterns(patterns)
        rng = np.random.default_rng(self.seed)
        self.pole_ = quat.mean(x)
        x = np.ascontiguousarray(quat.align_hemisphere(x, self.pole_))
        positions = self._layout()
        n_nodes = positions.shape[0]
        if self.init == "positions":
            weights = quat.align_hemisphere(positions, self.pole_)
        else:
            weights = quat.align_hemisphere(quat.random(n_nodes, seed=rng), self.pole_)

        # Spatial blocks (positions never move, so this and the culling bounds are computed once).
        block = max(self._BLOCK, -(-n_nodes // 256))
        perm, bounds = _spatial_blocks(quat.align_hemisphere(positions, self.pole_), block)
        pos_b = positions[perm]
        cull2 = np.ascontiguousarray(_cull_bounds(pos_b, bounds).T)
        pos_t = np.ascontiguousarray(pos_b.T)
        w_t = np.ascontiguousarray(weights[perm].T)
        # Winner by position, fixed for the whole training.
        ptree = cKDTree(np.concatenate([pos_b, -pos_b]))
        winners = ptree.query(x, k=1, workers=1)[1] % n_nodes

        usage, _ = self._usage(weights, x)
        usage = np.argsort(perm)[usage]  # into block order
        self.n_updates_ = 0
        t_kernel = c_kernel = 0.0

        def run_epoch(order: NDArray[np.int64], lam: float, width: float) -> None:
            nonlocal t_kernel, c_kernel
            t0, c0 = time.perf_counter(), time.process_time()
            # Hand blocks to threads one at a time: with a static split, on a busy machine one
            # thread waits for the other at the end of every epoch.
            chunk = numba.set_parallel_chunksize(1)
            self.n_updates_ += int(
                _kernels.rigid_epoch(
                    w_t, pos_t, bounds, cull2, x[order], winners[order], lam, width, self.truncation
                )
            )
            numba.set_parallel_chunksize(chunk)
            t_kernel += time.perf_counter() - t0
            c_kernel += time.process_time() - c0

        t_setup = time.perf_counter() - t_start
        self._train_epochs(x, w_t, usage, rng, run_epoch)
        inv = np.argsort(perm)
        self.positions_ = positions
        self.weights_ = np.ascontiguousarray(quat.align_hemisphere(w_t.T[inv], self.pole_))
        self._finish_fit(x)
        self.boundary_ = None
        if self.method == "default":
            from rigidmap.boundary import LocalBoundary

            self.boundary_ = LocalBoundary(seed=self.seed).fit(x, groups=groups, times=times)
            self.threshold_ = float(self.boundary_.epsilon_)
        total = time.perf_counter() - t_start
        self.timing_ = {
            "setup": t_setup,
            "kernel": t_kernel,
            "kernel_cpu": c_kernel,
            "bookkeeping": total - t_setup - t_kernel,
            "total": total,
        }
        return self

    # ------------------------------------------------------------------ default mode

    def _boundary(self) -> Any:
        self._check_fitted()
        return self.boundary_ if self.method == "default" else None

    def distance(self, x: ArrayLike) -> Array:
        """Paper mode: rotation angle (radians) to :meth:`respond`. Default mode: the local hull
        distance of :meth:`rigidmap.boundary.LocalBoundary.test` (radians). Shape (n,)."""
        b = self._boundary()
        if b is None:
            return super().distance(x)
        _, xn = check_quaternions(x)
        return b._test(xn)[1]

    def is_valid(self, x: ArrayLike) -> NDArray[np.bool_]:
        """Paper mode: ``distance(x) <= threshold_``; default mode: the local hull test. (n,) bool."""
        b = self._boundary()
        if b is None:
            return super().is_valid(x)
        _, xn = check_quaternions(x)
        return b._test(xn)[0]

    def correct(self, x: ArrayLike, *, halvings: int = 20) -> correction.CorrectionResult:
        """Leave valid inputs as they are; move invalid ones onto the boundary of the learned region.

        Paper mode: :meth:`QuaternionMap.correct` (dichotomic search toward the response).
        Default mode: :meth:`rigidmap.boundary.LocalBoundary.correct` (arc search toward the
        nearest point of the local hull, then boundary-patch refinement; ``halvings`` bisection
        steps per stage). ``node`` is each input's usage winner (nearest weight) in both modes.
        """
        b = self._boundary()
        if b is None:
            return super().correct(x, halvings=halvings)
        raw, xn = check_quaternions(x)
        res = b.correct(raw, halvings=halvings)
        node = self._nearest(xn)[1] if self.smooth <= 1 else None
        return dataclasses.replace(res, node=node)

    def _manifest(self) -> dict[str, Any]:
        out = super()._manifest()
        if self.boundary_ is not None:
            out["boundary_calibration"] = self.boundary_.calibration_
        return out

    def _extra_arrays(self) -> dict[str, np.ndarray]:
        if self.boundary_ is None:
            return {}
        arrays = self.boundary_.to_arrays()
        arrays.pop("calibration")  # in the manifest instead
        return {_BOUNDARY_PREFIX + k: v for k, v in arrays.items()}

    def _load_extra(self, data: Any, manifest: dict[str, Any]) -> None:
        self.boundary_ = None
        if self.method != "default":
            return
        from rigidmap.boundary import LocalBoundary

        keys = [k for k in data.files if k.startswith(_BOUNDARY_PREFIX)]
        arrays = {k[len(_BOUNDARY_PREFIX) :]: data[k] for k in keys}
        arrays["calibration"] = np.array(json.dumps(manifest.get("boundary_calibration", {})))
        try:
            self.boundary_ = LocalBoundary.from_arrays(arrays)
        except ValueError as exc:
            raise ValueError(f"default-mode map without a valid local boundary: {exc}") from None
        self.threshold_ = float(self.boundary_.epsilon_)
