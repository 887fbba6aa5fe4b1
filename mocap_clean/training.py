"""Training one joint's map: the method's estimator, nearly constant joints, the worker pool.

Per joint (:meth:`mocap_clean.models.ModelSet.train` does this for every modelled joint):

1. gather the valid (unmasked) frames of every training file (:func:`joint_frames`);
2. reference = the sign-robust mean of them (:func:`rigidmap.quaternion.mean`); every quaternion is
   flipped into the reference's hemisphere, at training and at cleanup;
3. when there are more than ``max_patterns`` frames, keep ``max_patterns`` of them, **evenly strided**
   over the concatenated frames (``floor(k·n/max_patterns)``): deterministic, independent of the seed,
   and it keeps the whole time range of every file;
4. train the estimator of the method (:func:`build_map`: ``rigidmap.default_estimator(seed=...,
   **map_params)`` for ``"local"``, its map smaller by default (:data:`LOCAL_MAP_DEFAULTS`),
   ``rigidmap.RigidMap(seed=..., **map_params)`` for ``"paper"``); the per-joint seed
   (:func:`joint_seed`) is derived from ``seed`` and the joint's name, so results do not depend
   on ``n_jobs`` or on which joints are trained.

Nearly constant joints (the spread — the largest angle of a training frame from the reference — is
below :data:`CONSTANT_SPREAD_DEG`; fingers and End-Site parents in CMU files) get a small map
(at most :data:`CONSTANT_MAX_NODES` nodes, at most :data:`CONSTANT_MAX_PATTERNS` patterns), so they
train in milliseconds, and a threshold floor of :data:`CONSTANT_THRESHOLD_FLOOR_DEG`: a constant
track would otherwise get a threshold of ~1e-8 rad and every frame of another take whose constant
differs by a rounding of the file's decimals would be flagged. The floor is recorded in the summary.

Joints train in parallel (:func:`run_tasks`; ``pool="auto"`` uses threads when numba's threading
layer is thread-safe, else spawned processes); each joint's map depends only on its data and
derived seed, so the model is bitwise the same for any ``n_jobs`` and pool.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import hashlib
import math
import os
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

import rigidmap
from rigidmap import quaternion as Q

from .errors import ConfigError
from .motion import Motion
from .workers import process_pool

if TYPE_CHECKING:
    from rigidmap import RigidMap

__all__ = [
    "CONSTANT_MAX_NODES",
    "CONSTANT_MAX_PATTERNS",
    "CONSTANT_SPREAD_DEG",
    "CONSTANT_THRESHOLD_FLOOR_DEG",
    "LOCAL_MAP_DEFAULTS",
    "METHODS",
    "POOLS",
    "JointTask",
    "build_map",
    "canonical_method",
    "joint_frames",
    "joint_seed",
    "joint_task",
    "run_tasks",
    "set_threshold",
    "warm_kernels",
]

#: A joint whose training frames all lie within this angle (degrees) of the reference is "constant".
CONSTANT_SPREAD_DEG = 0.5
#: Threshold floor (degrees) for constant joints.
CONSTANT_THRESHOLD_FLOOR_DEG = 1.0
#: Map size cap for constant joints (point layouts whose size is chosen: superfib, osphere).
CONSTANT_MAX_NODES = 64
#: Pattern cap for constant joints.
CONSTANT_MAX_PATTERNS = 256

#: The methods a model set is trained with: the local boundary (the default) and the paper's.
METHODS = ("local", "paper")
#: The local method's map parameters when not given (the paper's stay those of
#: :class:`rigidmap.RigidMap`: 2,000 nodes, 30 epochs). Its test and correction are the local
#: boundary's, fitted on the patterns themselves: the map only names each frame's nearest node
#: (the node coverage of the reports), which a smaller map does as well (docs/tuning.md, section
#: "The local method's map"). 250 nodes: a 300-frame take can visit all of them; 10 epochs: the
#: neighbourhood is a fifth of their spacing by then; weights trained on 1,000 of the patterns
#: (4 a node; the boundary is fitted on all of them).
LOCAL_MAP_DEFAULTS: dict[str, Any] = {"n_nodes": 250, "max_epochs": 10, "map_patterns": 1000}
#: Older names still read (pipeline files, model manifests): "default" was the local method.
_METHOD_ALIASES = {"default": "local"}

_SIZED_LAYOUTS = {"superfib", "osphere"}
#: How joints run in parallel (see :meth:`mocap_clean.models.ModelSet.train`).
POOLS = ("auto", "thread", "process", "serial")

Progress = Callable[[int, int, str], None]


def joint_seed(seed: int, name: str) -> int:
    """A per-joint seed from the set seed and the joint name (stable across runs and n_jobs)."""
    digest = hashlib.sha256(f"{int(seed)}:{name}".encode()).digest()
    return int.from_bytes(digest[:4], "little") & 0x7FFFFFFF


def _strided(n: int, m: int) -> NDArray[np.int64]:
    """``m`` indices evenly strided over ``range(n)`` (all of them when ``n <= m``)."""
    if n <= m:
        return np.arange(n, dtype=np.int64)
    return (np.arange(m, dtype=np.int64) * n) // m


def canonical_method(method: str) -> str:
    """The name of a method, one of :data:`METHODS` (``"default"`` is read as ``"local"``).

    Raises
    ------
    ConfigError
        For a name that is neither.
    """
    name = _METHOD_ALIASES.get(method, method)
    if name not in METHODS:
        raise ConfigError(f"unknown method {method!r}; expected one of {', '.join(METHODS)}")
    return name


def build_map(method: str, **params: Any) -> RigidMap:
    """The unfitted estimator of one joint for ``method`` (a name of :data:`METHODS`).

    ``"local"``: :func:`rigidmap.default_estimator` (the Rigid Map composed with a local
    boundary; ``params`` may hold parameters of both), with the map parameters of
    :data:`LOCAL_MAP_DEFAULTS` that ``params`` does not set. ``"paper"``:
    :class:`rigidmap.RigidMap` (its own defaults).

    Raises
    ------
    TypeError, ValueError
        For a parameter the estimator does not take or a bad value.
    """
    if canonical_method(method) == "local":
        return rigidmap.default_estimator(**{**LOCAL_MAP_DEFAULTS, **params})
    return rigidmap.RigidMap(**params)


@dataclass
class JointTask:
    """One joint's training: its patterns (aligned), the estimator's parameters and method, the
    threshold floor (radians, 0: none), and the take id and time of each pattern."""

    name: str
    patterns: NDArray[np.float64]
    params: dict[str, Any]
    floor_rad: float
    groups: NDArray[np.int64] | None = None
    times: NDArray[np.float64] | None = None
    method: str = "local"


def set_threshold(rm: RigidMap, angle: float) -> None:
    """Set a fitted map's validity threshold to ``angle`` (radians of rotation).

    :meth:`rigidmap.RigidMap.set_threshold` (the paper's threshold and, when composed, the local
    boundary's tolerance); a composed map's calibration record notes the angle as the threshold
    floor.
    """
    rm.set_threshold(float(angle))
    if rm.boundary_ is not None:
        rm.boundary_.calibration_["threshold_floor_deg"] = math.degrees(float(angle))


def _fit(task: JointTask) -> tuple[str, Any, float]:
    """Train one joint's map (runs in a worker process or thread)."""
    t0 = time.perf_counter()
    rm = build_map(task.method, **task.params)
    rm.fit(task.patterns, groups=task.groups, times=task.times)
    if task.floor_rad > 0.0 and float(rm.threshold_) < task.floor_rad:
        set_threshold(rm, task.floor_rad)
    return task.name, rm, time.perf_counter() - t0


def _fit_one_thread(task: JointTask) -> tuple[str, Any, float]:
    """:func:`_fit` with one numba thread in this worker thread: the pool's threads are the
    parallelism, and two parallel kernels of two threads each on two cores only slow both."""
    import numba

    before = numba.get_num_threads()
    numba.set_num_threads(1)  # thread-local in numba: the other workers keep their own count
    try:
        return _fit(task)
    finally:
        numba.set_num_threads(before)


def warm_kernels(maps: Sequence[Any]) -> None:
    """Run the test and the correction of one map of each method on a few rotations near it and
    far from it, unless numba's on-disk cache holds their kernels already: a fresh install
    otherwise compiles them in every worker of its first ``clean``, for tens of seconds. Changes
    nothing in the maps but the search structures they build on first use."""
    seen: set[bool] = set()  # one composed map and one paper map at most
    rng = np.random.default_rng(0)
    for rm in maps:
        composed = getattr(rm, "boundary_", None) is not None
        if composed in seen:
            continue
        seen.add(composed)
        if _cached(composed):
            continue  # loading them here would only add their load time to every training
        w = np.asarray(rm.weights_, dtype=np.float64)[:32]
        axis = rng.normal(size=(len(w), 3))
        axis /= np.linalg.norm(axis, axis=1, keepdims=True)
        half = np.radians(rng.uniform(2.0, 60.0, size=len(w)))[:, None] / 2.0
        turn = np.concatenate([np.cos(half), axis * np.sin(half)], axis=1)
        rm.correct(np.concatenate([w, Q.multiply(turn, w)]))


def _cached(composed: bool) -> bool:
    """Whether the last kernel the method's correction compiles has an on-disk cache index."""
    from rigidmap.boundary import search
    from rigidmap.neighbours import kernels

    sentinel = search._pool_eval_rows if composed else kernels.grid_any_within
    try:
        return Path(sentinel._cache._cache_file._index_path).is_file()
    except AttributeError:  # another numba's internals, or a kernel without a cache
        return False


def _threads_are_safe() -> bool:
    """Whether joints may train in threads: numba's parallel kernels are safe to launch from several
    threads under the ``tbb`` and ``omp`` threading layers, not under ``workqueue``."""
    try:
        import numba
    except ImportError:  # pragma: no cover - numba is a dependency
        return True
    with contextlib.suppress(ValueError):  # raises until a parallel kernel has run
        return numba.threading_layer() in ("tbb", "omp")
    layer = str(numba.config.THREADING_LAYER)
    if layer in ("tbb", "omp", "threadsafe"):
        return True
    if layer == "workqueue":
        return False
    import importlib

    for pool in ("tbbpool", "omppool"):  # "default" tries tbb, then omp, then workqueue
        try:
            importlib.import_module(f"numba.np.ufunc.{pool}")
            return True
        except ImportError:
            continue
    return False


def run_tasks(
    tasks: list[JointTask], n_jobs: int | None, pool: str, progress: Progress | None
) -> Iterator[tuple[str, Any, float]]:
    """Train the tasks' maps, ``n_jobs`` at a time in ``pool`` (one of :data:`POOLS`); yields
    ``(joint, fitted map, seconds)`` as each finishes, calling ``progress(done, total, joint)``."""
    total = len(tasks)
    if n_jobs is None:
        n_jobs = os.cpu_count() or 1
    n_jobs = max(1, min(int(n_jobs), total))
    if pool == "auto":
        pool = "thread" if _threads_are_safe() else "process"
    if n_jobs == 1 or pool == "serial":
        for done, task in enumerate(tasks, 1):
            out = _fit(task)
            if progress is not None:
                progress(done, total, task.name)
            yield out
        return
    fit = _fit
    if pool == "process":
        executor: cf.Executor = process_pool(n_jobs)  # one thread per training process
    else:
        executor = cf.ThreadPoolExecutor(max_workers=n_jobs)
        fit = _fit_one_thread
    try:
        # Largest jobs first so the pool does not end on one long joint.
        order = sorted(tasks, key=lambda t: -len(t.patterns) * (t.floor_rad == 0.0))
        futures = {executor.submit(fit, t): t.name for t in order}
        for done, fut in enumerate(cf.as_completed(futures), 1):
            out = fut.result()
            if progress is not None:
                progress(done, total, futures[fut])
            yield out
    except BaseException:
        executor.shutdown(wait=True, cancel_futures=True)  # do not train the rest for nothing
        raise
    executor.shutdown(wait=True)


def joint_frames(
    motions: Sequence[Motion], name: str
) -> tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.float64]]:
    """The valid frames of joint ``name`` over all ``motions``: quaternions ``(n, 4)``, and the
    take (index of the motion) and time (seconds) of each."""
    parts, take, when = [], [], []
    for i_m, m in enumerate(motions):
        j = m.joint_index(name)
        rows = np.flatnonzero(m.valid[:, j] & np.isfinite(m.quaternions[:, j]).all(axis=1))
        parts.append(m.quaternions[rows, j])
        take.append(np.full(rows.size, i_m, dtype=np.int64))
        when.append(rows * float(m.frame_time))
    q = np.concatenate(parts, axis=0) if parts else np.empty((0, 4))
    take_ids = np.concatenate(take) if take else np.empty(0, np.int64)
    frame_times = np.concatenate(when) if when else np.empty(0)
    return q, take_ids, frame_times


def joint_task(
    name: str,
    q: NDArray[np.float64],
    take_ids: NDArray[np.int64],
    frame_times: NDArray[np.float64],
    method: str,
    params: dict[str, Any],
    max_patterns: int,
) -> tuple[JointTask, dict[str, Any]]:
    """The training task of one joint's frames ``q`` (n ≥ 1), and what the summary records.

    Aligns the frames to their reference, makes a nearly constant joint's map small (with a
    threshold floor) and strides the frames down to the pattern cap.
    """
    q = Q.normalize(q)
    ref = Q.mean(q)
    q = Q.align_hemisphere(q, ref)
    spread = float(np.degrees(Q.angle(q, ref).max()))
    constant = spread < CONSTANT_SPREAD_DEG
    cap = max_patterns
    floor = 0.0
    if constant:
        cap = min(cap, CONSTANT_MAX_PATTERNS)
        floor = math.radians(CONSTANT_THRESHOLD_FLOOR_DEG)
        if str(params.get("layout", "superfib")) in _SIZED_LAYOUTS:
            params["n_nodes"] = min(int(params.get("n_nodes", 2000)), CONSTANT_MAX_NODES)
    keep = _strided(len(q), cap)
    patterns = np.ascontiguousarray(q[keep])
    # Take id and frame time of each pattern: the local method's calibration leaves out
    # ±0.5 s blocks of the same take (frame_time · frame).
    task = JointTask(name, patterns, params, floor, take_ids[keep], frame_times[keep], method)
    info = {
        "reference": ref,
        "training_frames": len(q),
        "patterns": len(patterns),
        "spread_deg": spread,
        "constant": constant,
        "threshold_floor_deg": math.degrees(floor),
        "seed": params["seed"],
        "params": params,
    }
    return task, info
