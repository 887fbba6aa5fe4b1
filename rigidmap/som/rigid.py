"""The Rigid Map: node positions fixed on S³, weights trained by slerp toward valid patterns.

:class:`RigidMap` is the paper's method (one global threshold, dichotomic correction); composed
with a :class:`rigidmap.boundary.LocalBoundary` (``boundary=``) it tests and corrects with the
local boundary instead, which :func:`default_estimator` builds.
"""

from __future__ import annotations

import copy
import dataclasses
import inspect
import json
import time
from typing import Any, ClassVar, Self

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

from rigidmap import correction, layouts
from rigidmap import quaternion as quat
from rigidmap.boundary import LocalBoundary
from rigidmap.som import kernels
from rigidmap.som.base import QuaternionMap, check_quaternions, chord_to_angle

__all__ = ["RigidMap", "default_estimator"]

Array = NDArray[np.float64]

#: An epoch runs on per-winner node lists when they hold at most this share of the nodes the block
#: kernel would visit (whole blocks that pass its cull): its vector loop is several times cheaper
#: per node, but visits whole blocks. Lists are not built when the block kernel visits more than
#: this many blocks per winner on average (a wide neighbourhood).
_LIST_SHARE = 0.25
_LIST_MAX_BLOCKS = 16

#: Prefix of the :class:`rigidmap.boundary.LocalBoundary` arrays inside a composed map's ``.npz``.
_BOUNDARY_PREFIX = "boundary_"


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

    Training: for each epoch ``t`` and each pattern ``x`` in seeded shuffled order, the winner is
    the node whose **position** is nearest ``x`` (fixed, so computed once), and every node moves
    ``w_i ← slerp(w_i, x, λ(t)·h_ci(t))`` with ``h_ci = exp(−‖p_c − p_i‖² / (φ·σ(t)²))``
    (antipodal-aware 4-D chord between positions), ``λ(t) = λ0·e^(−kλ·t)``, ``σ(t) = σ0·e^(−kσ·t)``.
    Training stops when no pattern's usage winner (nearest **weight**) changed over an epoch, or
    after ``max_epochs``.

    Without a boundary this is the paper's method: an input is valid when its distance to the
    response (the nearest weight) is within one global threshold, and an invalid input is
    corrected by dichotomic search toward its response. With ``boundary``, :meth:`is_valid`,
    :meth:`distance` and :meth:`correct` are those of the local boundary fitted beside the map;
    :meth:`respond` and :meth:`node_coverage` stay the map's.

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
        rotations already (all distances are antipodal-aware), and does about as well as the
        hemisphere layout of the same N (docs/tuning.md, section "Rigid Map schedule").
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
    truncation : float
        Updates with ``λ·h < truncation`` are skipped. Nodes are grouped once into spatially
        compact blocks with precomputed lower bounds of their distance to every possible winner,
        so a whole block beyond the cut-off radius is skipped without looking at its nodes (the
        result is the same as testing every node). Each skipped update would have moved a weight
        by less than ``truncation·π`` rad of rotation, and every slerp step is non-expansive, so a
        trained weight differs from the untruncated one by at most ``truncation·π`` times the
        number of skipped updates (≤ ``truncation·π·n·epochs``; 2·10⁻³ rad for 2000 patterns × 30
        epochs at the default 1e-8, and in practice orders of magnitude less —
        ``test_truncation_error_within_documented_bound`` checks it). 0 disables the truncation.
    seed : int
        Seeds the initial weights and the shuffles; the same seed gives the same map.
    map_patterns : int, optional
        Train the weights on at most this many of the patterns, evenly strided over them
        (``floor(k·n/map_patterns)``: deterministic, spanning their whole order); the paper's
        threshold, and the boundary when composed, still use every pattern. Default None: all.
        The epochs cost in proportion to the patterns they visit.
    boundary : LocalBoundary, optional
        An unfitted :class:`rigidmap.boundary.LocalBoundary`. ``fit`` fits a copy of it on the
        same (hemisphere-aligned) patterns into ``boundary_``, which then decides validity and
        corrections. Default None: the paper's method. :func:`default_estimator` builds the
        composed estimator the tool uses, with one seed for both.

    Notes
    -----
    The schedule defaults (σ0, kσ, λ0, kλ) were chosen on the 90° free-twist cone of
    ``python -m lab.demo``; the comparison is in docs/tuning.md, section "Rigid Map schedule".

    Attributes
    ----------
    positions_ : ndarray, shape (N, 4)
        Node positions (layout order).
    weights_ : ndarray, shape (N, 4)
        Trained weights, same order, in the hemisphere of ``pole_``.
    pole_ : ndarray, shape (4,)
        Sign-robust mean of the training patterns; inputs are compared sign-independently.
    threshold_ : float
        Validity threshold, radians of rotation: the paper's global threshold, or the boundary's
        ``epsilon_`` when composed.
    boundary_ : LocalBoundary or None
        The fitted copy of ``boundary`` (None without one).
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
        epochs' updates), ``"bookkeeping"`` (usage winners, history, threshold, boundary),
        ``"total"``; and ``"kernel_cpu"``, the CPU seconds of the kernel summed over its threads.
    """

    _ARRAYS: ClassVar[tuple[str, ...]] = ("positions_", "weights_", "pole_")
    _BLOCK = 64

    positions_: Array
    boundary_: LocalBoundary | None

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
        truncation: float = 1e-8,
        seed: int = 0,
        map_patterns: int | None = None,
        boundary: LocalBoundary | None = None,
    ) -> None:
        super().__init__(smooth=smooth, threshold_quantile=threshold_quantile)
        if layout not in layouts.NAMES:
            raise ValueError(f"Unknown layout {layout!r}; available: {', '.join(layouts.NAMES)}.")
        if int(n_nodes) != n_nodes or n_nodes < 1:
            raise ValueError(f"Expected `n_nodes` to be a positive integer, got {n_nodes!r}.")
        if map_patterns is not None and (int(map_patterns) != map_patterns or map_patterns < 1):
            raise ValueError(
                f"Expected `map_patterns` to be a positive integer or None, got {map_patterns!r}."
            )
        if boundary is not None and not isinstance(boundary, LocalBoundary):
            raise TypeError(
                f"Expected `boundary` to be a LocalBoundary or None, got {type(boundary).__name__}."
            )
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
        self.map_patterns = None if map_patterns is None else int(map_patterns)
        self.boundary = boundary

    def get_params(self) -> dict[str, Any]:
        return {
            "layout": self.layout,
            "n_nodes": self.n_nodes,
            "hemisphere": self.hemisphere,
            **self._schedule_params(),
            "map_patterns": self.map_patterns,
            "boundary": self.boundary,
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

    # ------------------------------------------------------------------ training

    def fit(
        self,
        patterns: ArrayLike,
        *,
        groups: ArrayLike | None = None,
        times: ArrayLike | None = None,
    ) -> Self:
        """Train on valid patterns (and fit the boundary beside the map, when composed).

        Parameters
        ----------
        patterns : array_like, shape (n, 4)
            Valid rotations (any sign; they are aligned to the hemisphere of their mean), n ≥ 1
            (n ≥ 2 with a boundary).
        groups, times : array_like, shape (n,), optional
            Take id and frame time (seconds) of each pattern, passed to
            :meth:`rigidmap.boundary.LocalBoundary.fit` so its calibration leaves out blocks of the
            same take around each held-out pattern (neighbouring frames are near-duplicates).
            Ignored without a boundary (the map itself is trained the same way either way).

        Returns
        -------
        self
        """
        t_start = time.perf_counter()
        x = self._check_patterns(patterns)
        rng = np.random.default_rng(self.seed)
        self.pole_ = quat.mean(x)
        x = np.ascontiguousarray(quat.align_hemisphere(x, self.pole_))
        x_all = x
        if self.map_patterns is not None and len(x) > self.map_patterns:
            # The weights learn from a strided subset; the threshold and boundary from all.
            x = x[(np.arange(self.map_patterns, dtype=np.int64) * len(x)) // self.map_patterns]
        positions = self._layout()
        n_nodes = positions.shape[0]
        if self.init == "positions":
            weights = quat.align_hemisphere(positions, self.pole_)
        else:
            weights = quat.align_hemisphere(quat.random(n_nodes, seed=rng), self.pole_)
        perm, bounds, cull2, pos_t, winners = self._blocks(positions, x)
        w_t = np.ascontiguousarray(weights[perm].T)
        usage, _ = self._usage(weights, x)
        usage = np.argsort(perm)[usage]  # into block order
        self.n_updates_ = 0
        t_kernel = c_kernel = 0.0

        def run_epoch(order: NDArray[np.int64], lam: float, width: float) -> None:
            nonlocal t_kernel, c_kernel
            t0, c0 = time.perf_counter(), time.process_time()
            d2max = kernels.cutoff2(lam, width, self.truncation)
            lists = self._near_lists(pos_t, bounds, cull2, d2max)
            if lists is not None:
                # A narrow neighbourhood: visit the few nodes each winner moves, not its blocks.
                self.n_updates_ += int(
                    kernels.rigid_epoch_lists(
                        w_t, pos_t, *lists, x[order], winners[order], lam, width
                    )
                )
            else:
                # Hand blocks to threads one at a time: with a static split, on a busy machine
                # one thread waits for the other at the end of every epoch.
                chunk = numba.set_parallel_chunksize(1)
                self.n_updates_ += int(
                    kernels.rigid_epoch(
                        w_t, pos_t, bounds, cull2, x[order], winners[order], lam, width,
                        self.truncation,
                    )
                )  # fmt: skip
                numba.set_parallel_chunksize(chunk)
            t_kernel += time.perf_counter() - t0
            c_kernel += time.process_time() - c0

        t_setup = time.perf_counter() - t_start
        # From here the usage searches see the weights in block order: prune by those blocks.
        self._scan_blocks = (bounds, usage)
        try:
            self._train_epochs(x, w_t, usage, rng, run_epoch)
        finally:
            self.__dict__.pop("_scan_blocks", None)
        inv = np.argsort(perm)
        self.positions_ = positions
        self.weights_ = np.ascontiguousarray(quat.align_hemisphere(w_t.T[inv], self.pole_))
        self._finish_fit(x_all)
        self.boundary_ = None
        if self.boundary is not None:
            fresh = LocalBoundary(**self.boundary.get_params())
            self.boundary_ = fresh.fit(x_all, groups=groups, times=times)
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

    def _usage_scan(self, weights: Array, patterns: Array) -> tuple[NDArray[np.int64], Array]:
        """:meth:`QuaternionMap._usage_scan` during :meth:`fit`, by blocks of nodes: the same
        winners and chords (:func:`kernels.usage_by_blocks`), seeded by the previous ones."""
        blocks = self.__dict__.get("_scan_blocks")
        if blocks is None or len(blocks[1]) != len(patterns):
            return super()._usage_scan(weights, patterns)
        bounds, start = blocks
        starts = bounds[:-1]
        of = np.repeat(np.arange(starts.size), np.diff(bounds))
        aligned = quat.align_hemisphere(weights, weights[starts][of])
        centres = np.add.reduceat(aligned, starts, axis=0)
        centres /= np.linalg.norm(centres, axis=1, keepdims=True)
        radii = np.maximum.reduceat(quat.chord(weights, centres[of]), starts) + 1e-7
        idx, d = kernels.usage_by_blocks(
            np.ascontiguousarray(weights.T), bounds, centres, radii, patterns, start
        )
        self._scan_blocks = (bounds, idx)
        return idx, d

    @staticmethod
    def _near_lists(
        pos_t: Array, bounds: NDArray[np.int64], cull2: NDArray[np.float32], d2max: float
    ) -> tuple[NDArray[np.int64], NDArray[np.int64]] | None:
        """:func:`kernels.near_lists` when visiting them beats the block kernel, else None."""
        n_nodes = pos_t.shape[1]
        if d2max < 0.0:
            return None  # nothing moves: the block kernel skips every block at once
        # Nodes the block kernel visits per winner (whole blocks that pass the cull), summed.
        sizes = np.diff(bounds)
        visits = int(sizes @ np.count_nonzero(cull2 <= np.float64(d2max), axis=1))
        if visits > _LIST_MAX_BLOCKS * n_nodes * int(sizes.max()):
            return None
        starts, nodes = kernels.near_lists(pos_t, bounds, cull2, d2max)
        return (starts, nodes) if nodes.size <= _LIST_SHARE * visits else None

    def _blocks(self, positions: Array, x: Array) -> tuple[Any, ...]:
        """The epoch kernel's fixed inputs: node blocks, their culling bounds, the winners.

        Positions never move, so the blocks (spatially compact, :func:`_spatial_blocks`), the
        lower bounds of :func:`_cull_bounds` and each pattern's winner (nearest position) are
        computed once per fit.

        Returns
        -------
        perm : ndarray of int64, shape (N,)
            Block order of the nodes.
        bounds : ndarray of int64, shape (B + 1,)
        cull2 : ndarray of float32, shape (B, N)
        pos_t : ndarray, shape (4, N)
            Positions in block order, component-major.
        winners : ndarray of int64, shape (n,)
            Winner of each pattern, in block order.
        """
        n_nodes = positions.shape[0]
        block = max(self._BLOCK, -(-n_nodes // 256))
        perm, bounds = _spatial_blocks(quat.align_hemisphere(positions, self.pole_), block)
        pos_b = positions[perm]
        cull2 = np.ascontiguousarray(_cull_bounds(pos_b, bounds).T)
        pos_t = np.ascontiguousarray(pos_b.T)
        from scipy.spatial import cKDTree  # training only

        ptree = cKDTree(np.concatenate([pos_b, -pos_b]))
        winners = ptree.query(x, k=1, workers=1)[1] % n_nodes
        return perm, bounds, cull2, pos_t, winners

    # ------------------------------------------------------------------ usage with a boundary

    def distance(self, x: ArrayLike) -> Array:
        """Distance of each input, radians, shape (n,).

        Without a boundary: the rotation angle to :meth:`respond`. With one: the local hull
        distance of :meth:`rigidmap.boundary.LocalBoundary.test`.
        """
        self._check_fitted()
        if self.boundary_ is None:
            return super().distance(x)
        return self.boundary_.distance(x)

    def is_valid(self, x: ArrayLike) -> NDArray[np.bool_]:
        """Whether each input lies in the learned region, shape (n,) bool.

        Without a boundary: ``distance(x) <= threshold_``. With one: the local boundary's test.
        """
        self._check_fitted()
        if self.boundary_ is None:
            return super().is_valid(x)
        return self.boundary_.is_valid(x)

    def correct(self, x: ArrayLike, *, halvings: int = 20) -> correction.CorrectionResult:
        """Leave valid inputs as they are; move invalid ones onto the boundary of the learned region.

        Without a boundary: :meth:`QuaternionMap.correct` (dichotomic search toward the
        response). With one: :meth:`rigidmap.boundary.LocalBoundary.correct` (arc search toward
        the nearest point of the local hull, then boundary-patch refinement; ``halvings``
        bisection steps per stage). ``node`` is each input's usage winner (nearest weight) either
        way, when ``smooth ≤ 1``.
        """
        self._check_fitted()
        if self.boundary_ is None:
            return super().correct(x, halvings=halvings)
        raw, xn = check_quaternions(x)
        res = self.boundary_.correct(raw, halvings=halvings)
        node = self._nearest(xn)[1] if self.smooth <= 1 else None
        return dataclasses.replace(res, node=node)

    def set_threshold(self, angle: float) -> None:
        """Set the fitted map's validity threshold to ``angle`` (radians of rotation).

        Sets the paper's threshold (see :meth:`QuaternionMap.set_threshold`) and, when composed,
        the boundary's tolerance (:meth:`rigidmap.boundary.LocalBoundary.set_epsilon`).
        """
        super().set_threshold(angle)
        if self.boundary_ is not None:
            self.boundary_.set_epsilon(float(angle))

    def without_boundary(self) -> RigidMap:
        """The paper's method on this fitted map: a copy without the boundary.

        The copy shares the trained arrays (never modified in place) and tests with the paper's
        global threshold (as :meth:`set_threshold` last set it, else as trained).
        """
        self._check_fitted()
        if self._grid_radius is not None:
            self._grid_lists()  # built once here, shared by every copy
        out = copy.copy(self)
        out.boundary = None
        out.boundary_ = None
        out.threshold_ = float(chord_to_angle(np.array(self._chord_threshold)))
        return out

    # ------------------------------------------------------------------ persistence

    def _method(self) -> str:
        return "paper" if self.boundary is None else "local"

    def _saved_parameters(self) -> dict[str, Any]:
        # The boundary's parameters are saved with its arrays; map_patterns only when set, so
        # that a map trained on all its patterns is saved as before it existed.
        params = {k: v for k, v in self.get_params().items() if k != "boundary"}
        if params["map_patterns"] is None:
            del params["map_patterns"]
        return params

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

    def _load_extra(self, data: Any, manifest: dict[str, Any], method: str) -> None:
        self.boundary_ = None
        if method == "paper":
            return
        if method != "local":
            raise ValueError(f"unknown method {method!r} (expected 'local' or 'paper').")
        keys = [k for k in data.files if k.startswith(_BOUNDARY_PREFIX)]
        arrays = {k[len(_BOUNDARY_PREFIX) :]: data[k] for k in keys}
        arrays["calibration"] = np.array(json.dumps(manifest.get("boundary_calibration", {})))
        try:
            self.boundary_ = LocalBoundary.from_arrays(arrays)
        except ValueError as exc:
            raise ValueError(f"local-boundary map without a valid local boundary: {exc}") from None
        # The unfitted estimator the saved boundary was fitted from.
        self.boundary = LocalBoundary(**self.boundary_.get_params())
        self.threshold_ = float(self.boundary_.epsilon_)


def default_estimator(**params: Any) -> RigidMap:
    """The estimator the tool uses by default: a Rigid Map composed with a local boundary.

    ``RigidMap(boundary=LocalBoundary(...), ...)``, unfitted, with ``fit``, ``is_valid``,
    ``distance``, ``correct``, ``respond``, ``node_coverage`` and ``save``/``load``.

    Parameters
    ----------
    **params
        Keyword parameters of :class:`RigidMap` and of :class:`rigidmap.boundary.LocalBoundary`,
        each passed to the estimator that takes it; ``seed`` goes to both.

    Returns
    -------
    RigidMap

    Raises
    ------
    TypeError
        For a name neither estimator takes.
    """
    map_names = set(inspect.signature(RigidMap).parameters) - {"boundary"}
    boundary_names = set(inspect.signature(LocalBoundary).parameters)
    unknown = sorted(set(params) - map_names - boundary_names)
    if unknown:
        raise TypeError(
            f"default_estimator() got unexpected keyword argument(s) {', '.join(unknown)}; "
            "it takes the parameters of RigidMap and of LocalBoundary."
        )
    boundary = LocalBoundary(**{k: v for k, v in params.items() if k in boundary_names})
    return RigidMap(**{k: v for k, v in params.items() if k in map_names}, boundary=boundary)
