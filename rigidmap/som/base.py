"""The usage side every map shares: response, distance, threshold test, correction, save/load.

:class:`QuaternionMap` is the base of :class:`rigidmap.som.RigidMap` and
:class:`rigidmap.som.QuaternionSOM`, which differ only in how they train their weights; this module
also holds the input check and the training schedule both use.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any, ClassVar, Self

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rigidmap import __version__, correction
from rigidmap import quaternion as quat
from rigidmap.exceptions import NotFittedError
from rigidmap.neighbours import kernels as nearest

__all__ = ["FORMAT_VERSION", "READ_VERSIONS", "QuaternionMap", "check_quaternions"]

Array = NDArray[np.float64]

#: Version of the ``.npz`` layout written by :meth:`QuaternionMap.save`. Version 2 records the
#: method (``"local"`` or ``"paper"``) beside the constructor parameters; version 1 kept it as the
#: ``method`` parameter (``"default"`` or ``"paper"``). The arrays are the same in both.
FORMAT_VERSION = 2
#: Format versions :meth:`QuaternionMap.load` reads.
READ_VERSIONS = (1, 2)
#: Names of the two methods as manifests record them; ``"default"`` is how version 1 named
#: ``"local"``.
METHODS = ("local", "paper")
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


def chord_to_angle(d: Array) -> Array:
    """Euclidean chord between unit 4-vectors → rotation angle (radians): ``4·asin(d/2)``."""
    return 4.0 * np.arcsin(np.minimum(0.5 * d, 1.0))


class QuaternionMap:
    """Usage side shared by every map: response, distance, threshold test, correction, save/load.

    A subclass trains ``weights_`` (and sets ``pole_``, ``history_``, ``n_epochs_``, ``converged_``)
    in ``fit`` and then calls :meth:`_finish_fit`. The test and the correction go through
    :meth:`_test` and :meth:`_respond`, the two replaceable steps of :func:`correction.dichotomic`.
    This is the paper's method: one global threshold on the distance to the response.
    """

    _ARRAYS: ClassVar[tuple[str, ...]] = ("weights_", "pole_")

    weights_: Array
    pole_: Array
    threshold_: float
    history_: dict[str, Array]
    n_epochs_: int
    converged_: bool

    def __init__(self, *, smooth: int, threshold_quantile: float) -> None:
        if int(smooth) != smooth or smooth < 0:
            raise ValueError(f"Expected `smooth` to be a non-negative integer, got {smooth!r}.")
        if not 0.0 < threshold_quantile <= 1.0:
            raise ValueError(
                f"Expected `threshold_quantile` in (0, 1], got {threshold_quantile!r}."
            )
        self.smooth = int(smooth)
        self.threshold_quantile = float(threshold_quantile)
        self._ktree: tuple | None = None  # set when fitted or loaded
        self._tree: Any = None  # a cKDTree over ±weights, built on the first k > 1 search
        self._grid: tuple | None = None
        self._grid_radius: float | None = None

    # ------------------------------------------------------------------ parameters

    def get_params(self) -> dict[str, Any]:
        """Constructor keyword arguments of this map."""
        raise NotImplementedError

    def set_params(self, **params: Any) -> Self:
        """Set constructor parameters (validated as the constructor does); returns ``self``.

        A fitted map keeps its fit: ``smooth`` applies from the next call, the others from the
        next ``fit``.
        """
        unknown = sorted(set(params) - set(self.get_params()))
        if unknown:
            raise ValueError(
                f"Invalid parameters {unknown} for {type(self).__name__}; "
                f"valid ones are {sorted(self.get_params())}."
            )
        checked = type(self)(**{**self.get_params(), **params})
        for name in params:
            setattr(self, name, getattr(checked, name))
        return self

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
        if self._ktree is None:
            raise NotFittedError.of(self)

    def _build_tree(self) -> None:
        w = self.weights_
        # Both signs: the Euclidean nearest of ±w is the antipodal-aware nearest rotation.
        self._points = np.ascontiguousarray(np.concatenate([w, -w]))
        self._tree = None
        self._grid = None
        self._grid_radius = None
        self._ktree = nearest.exact_tree(w)

    def _build_grid(self, radius: float) -> None:
        """Fixed-radius bucket grid over ±weights (numba) for :meth:`_test` ("some weight within
        the threshold", stopping at the first one found), built on the first paper-mode test.

        ``radius`` is set just above the largest training distance, which makes the test a grid
        lookup for every query. Nearest-weight searches do not use it: on maps whose weights are
        bunched far tighter than the radius one cell lists the whole map, so they go to the k-d
        tree of :func:`rigidmap.neighbours.kernels.exact_tree`, whose distances are computed the same
        way (see docs/tuning.md, section "Nearest-weight search"). Deferred because its lists
        take about 9 MB per map and a composed map never tests this way.
        """
        self._grid = None
        self._grid_radius = float(radius)

    def _grid_lists(self) -> tuple:
        """``(offsets, items, g, cell, radius)`` of the bucket grid of :meth:`_build_grid`."""
        if self._grid is None:
            assert self._grid_radius is not None
            radius = self._grid_radius
            g = int(min(32, max(1, np.ceil(4.0 / radius))))  # cells of side ≈ radius / 2
            cell = 2.0 / g
            offsets, items = nearest.grid_build(self._points, g, cell, radius)
            self._grid = (offsets, items, g, cell, radius)
        return self._grid

    def _nearest(self, xn: Array, k: int = 1) -> tuple[Array, NDArray[np.int64]]:
        """Chord distance(s) to, and node index(es) of, the nearest weight(s) (sign-aware)."""
        assert self._ktree is not None
        n_nodes = self.weights_.shape[0]
        if k == 1:
            # Exact nearest by the numba k-d tree (adapts to bunched weights, where the bucket
            # grid lists the whole map in one cell); distances bit-identical to the grid's test.
            idx, d = nearest.tree_nearest(np.ascontiguousarray(xn), *self._ktree)
            return d, idx % n_nodes
        if self._tree is None:
            from scipy.spatial import cKDTree  # here: scipy.spatial costs ~0.4 s to import

            self._tree = cKDTree(self._points, balanced_tree=True, compact_nodes=True)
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
        return chord_to_angle(self._chord_distance(xn))

    def _test(self, xn: Array) -> NDArray[np.bool_]:
        """The paper's validity test: the distance to the response within one global threshold."""
        if self.smooth <= 1 and self._grid_radius is not None:
            offsets, items, g, cell, _ = self._grid_lists()
            return nearest.grid_any_within(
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

        Dichotomic search (the paper's method) on the slerp arc from the input to its response; see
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
            distance=chord_to_angle(chord),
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
        return float(np.mean(chord_to_angle(d)))

    # ------------------------------------------------------------------ fitting helpers

    @staticmethod
    def _check_patterns(patterns: ArrayLike) -> Array:
        raw, xn = check_quaternions(patterns, "patterns")
        if raw.shape[0] == 0:
            raise ValueError("Cannot fit a map on an empty training set: `patterns` has 0 rows.")
        return xn

    def _usage(self, weights: Array, patterns: Array) -> tuple[NDArray[np.int64], Array]:
        """Usage winners (nearest weight, sign-aware) and their chord distances, during training.

        Both searches are exact. A KD-tree is fast while the weights are spread out, but slow
        when they are bunched together (the early epochs with a wide neighbourhood), where a
        brute-force scan (numba, cost independent of the arrangement) is used instead.
        """
        pole = self.pole_
        spread_w = np.mean(quat.chord(weights, quat.normalize(np.mean(weights, axis=0))))
        spread_x = np.mean(quat.chord(patterns, pole))
        if spread_w < 0.5 * spread_x:
            return self._usage_scan(weights, patterns)
        from scipy.spatial import cKDTree  # training only

        tree = cKDTree(np.concatenate([weights, -weights]))
        d, idx = tree.query(patterns, k=1, workers=1)
        return idx % weights.shape[0], d

    def _usage_scan(self, weights: Array, patterns: Array) -> tuple[NDArray[np.int64], Array]:
        """The brute-force branch of :meth:`_usage` (a subclass may prune it, same result)."""
        return nearest.nearest_by_dot(np.ascontiguousarray(weights.T), patterns)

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
            hist["quantization_error"].append(float(np.mean(chord_to_angle(d))))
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
        self.threshold_ = float(chord_to_angle(np.array(self._chord_threshold)))

    # ------------------------------------------------------------------ threshold

    def set_threshold(self, angle: float) -> None:
        """Set the fitted map's validity threshold to ``angle`` (radians of rotation).

        The test compares 4-D chords, so the chord of that angle, ``2·sin(angle/4)``, is stored
        beside ``threshold_``; both are saved with the map. A negative ``angle`` makes every input
        invalid.
        """
        self._check_fitted()
        angle = float(angle)
        self.threshold_ = angle
        self._chord_threshold = float(2.0 * math.sin(angle / 4.0)) if angle > 0 else angle

    # ------------------------------------------------------------------ persistence

    def _method(self) -> str:
        """The method a manifest records, one of :data:`METHODS`."""
        return "paper"

    def _saved_parameters(self) -> dict[str, Any]:
        """The constructor parameters a manifest records (JSON types)."""
        return self.get_params()

    def _manifest(self) -> dict[str, Any]:
        return {
            "format_version": FORMAT_VERSION,
            "class": type(self).__name__,
            "rigidmap_version": __version__,
            "method": self._method(),
            "parameters": self._saved_parameters(),
            "threshold": self.threshold_,
            "chord_threshold": self._chord_threshold,
            "grid_radius": self._grid_radius,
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

    def _load_extra(self, data: Any, manifest: dict[str, Any], method: str) -> None:
        """Restore what :meth:`_extra_arrays` saved for ``method`` (default: the paper's, nothing)."""
        if method != "paper":
            raise ValueError(f"a {type(self).__name__} holds the paper's method, not {method!r}.")

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> Self:
        """Read a map written by :meth:`save` (any of the format versions :data:`READ_VERSIONS`).

        Raises
        ------
        ValueError
            The file is not a map of this class, or was written in a format version this rigidmap
            does not read (the message names the file and the versions).
        """
        path = Path(path)
        with np.load(path, allow_pickle=False) as data:
            if "manifest" not in data.files:
                raise ValueError(f"{path}: not a rigidmap file (no manifest).")
            manifest = json.loads(str(data["manifest"]))
            version = manifest.get("format_version")
            if version not in READ_VERSIONS:
                raise ValueError(
                    f"{path}: format version {version!r} cannot be read by this rigidmap "
                    f"(reads format versions {', '.join(map(str, READ_VERSIONS))})."
                )
            if manifest.get("class") != cls.__name__:
                raise ValueError(
                    f"{path}: holds a {manifest.get('class')!r}, not a {cls.__name__!r} "
                    f"(format version {version}); load it with {manifest.get('class')}.load."
                )
            params = dict(manifest["parameters"])
            # Version 1 kept the method among the parameters and named "local" "default".
            method = params.pop("method", "paper") if version == 1 else manifest["method"]
            method = "local" if method == "default" else method
            obj = cls(**params)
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
            obj._load_extra(data, manifest, method)
        return obj


def _schedule(epochs: int, start: float, decay: float) -> Array:
    """``start·exp(−decay·t)`` for ``t = 0 … epochs − 1``."""
    return start * np.exp(-decay * np.arange(epochs, dtype=np.float64))
