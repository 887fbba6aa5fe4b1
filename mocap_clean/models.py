"""Per-joint model sets: one :class:`rigidmap.RigidMap` per joint, trained on recordings known to be good.

A :class:`ModelSet` is trained from motions that share one skeleton, saved as one folder
(``manifest.json`` plus one ``.npz`` per joint) and loaded back to clean other takes of that skeleton
(:func:`mocap_clean.cleanup.clean`).

Training, per joint
-------------------
1. gather the valid (unmasked) frames of every training file;
2. reference = the sign-robust mean of them (:func:`rigidmap.quaternion.mean`); every quaternion is
   flipped into the reference's hemisphere, at training and at cleanup;
3. when there are more than ``max_patterns`` frames, keep ``max_patterns`` of them, **evenly strided**
   over the concatenated frames (``floor(k·n/max_patterns)``): deterministic, independent of the seed,
   and it keeps the whole time range of every file;
4. train ``RigidMap(method=..., seed=..., **map_params)``; the per-joint seed is derived from ``seed``
   and the joint's name, so results do not depend on ``n_jobs`` or on which joints are trained.

Nearly constant joints (the spread — the largest angle of a training frame from the reference — is
below :data:`CONSTANT_SPREAD_DEG`; fingers and End-Site parents in CMU files) get a small map
(at most :data:`CONSTANT_MAX_NODES` nodes, at most :data:`CONSTANT_MAX_PATTERNS` patterns), so they
train in milliseconds, and a threshold floor of :data:`CONSTANT_THRESHOLD_FLOOR_DEG`: a constant
track would otherwise get a threshold of ~1e-8 rad and every frame of another take whose constant
differs by a rounding of the file's decimals would be flagged. The floor is recorded in the summary.

Joints train in parallel (``n_jobs``; ``pool="auto"`` uses threads when numba's threading layer is
thread-safe, else spawned processes); each joint's map depends only on its data and derived seed, so
the model is bitwise the same for any ``n_jobs`` and pool.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import copy
import hashlib
import json
import math
import os
import re
import shutil
import tempfile
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rigidmap import quaternion as Q
from rigidmap.temporal import TemporalRule

from . import __version__
from .errors import ConfigError, MocapError, ModelError, SkeletonMismatchError
from .io.hashing import file_sha256
from .motion import Motion
from .workers import process_pool

__all__ = [
    "CONSTANT_MAX_NODES",
    "CONSTANT_MAX_PATTERNS",
    "CONSTANT_SPREAD_DEG",
    "CONSTANT_THRESHOLD_FLOOR_DEG",
    "FORMAT_VERSION",
    "JointModel",
    "ModelSet",
]

#: Version of the model folder layout (``manifest.json`` + ``.npz`` per joint).
FORMAT_VERSION = 1
MANIFEST_NAME = "manifest.json"

#: A joint whose training frames all lie within this angle (degrees) of the reference is "constant".
CONSTANT_SPREAD_DEG = 0.5
#: Threshold floor (degrees) for constant joints.
CONSTANT_THRESHOLD_FLOOR_DEG = 1.0
#: Map size cap for constant joints (point layouts whose size is chosen: superfib, osphere).
CONSTANT_MAX_NODES = 64
#: Pattern cap for constant joints.
CONSTANT_MAX_PATTERNS = 256

_SIZED_LAYOUTS = {"superfib", "osphere"}
_POOLS = ("auto", "thread", "process", "serial")

Progress = Callable[[int, int, str], None]


@dataclass(eq=False)
class JointModel:
    """The model of one joint.

    Attributes
    ----------
    name : str
        Joint name.
    index : int
        Index of the joint in the training skeleton.
    reference : ndarray, shape (4,)
        Hemisphere reference (scalar first, ``w ≥ 0``); inputs are flipped to ``q·reference ≥ 0``.
    map : rigidmap.RigidMap
        The fitted map (its ``threshold_`` is in radians).
    summary : dict
        Training summary: ``training_frames``, ``patterns``, ``threshold_deg``, ``epochs``,
        ``converged``, ``seconds``, ``spread_deg``, ``constant``, ``threshold_floor_deg``.
    seed : int
        The seed the map was trained with.
    file : str
        Name of the ``.npz`` inside the model folder.
    """

    name: str
    index: int
    reference: NDArray[np.float64]
    map: Any
    summary: dict[str, Any] = field(default_factory=dict)
    seed: int = 0
    file: str = ""

    @property
    def threshold_deg(self) -> float:
        """The map's validity threshold in degrees."""
        return math.degrees(float(self.map.threshold_))

    def align(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """Flip quaternions ``(n, 4)`` into the reference hemisphere."""
        return Q.align_hemisphere(q, self.reference)


# --------------------------------------------------------------------------------------- helpers
def _parent_names(names: Sequence[str], parents: Sequence[int]) -> dict[str, str | None]:
    return {n: (names[p] if p >= 0 else None) for n, p in zip(names, parents, strict=True)}


def _skeleton_differences(
    names: Sequence[str],
    parents: Sequence[int],
    ref_names: Sequence[str],
    ref_parents: Sequence[int],
) -> list[str]:
    """Describe how skeleton (names, parents) differs from the reference one; empty when equal.

    Joint order does not matter: joints are matched by name and compared by their parent's name.
    """
    missing = [n for n in ref_names if n not in set(names)]
    extra = [n for n in names if n not in set(ref_names)]
    parts = []
    if missing:
        parts.append("missing " + ", ".join(missing))
    if extra:
        parts.append("extra " + ", ".join(extra))
    mine = _parent_names(names, parents)
    theirs = _parent_names(ref_names, ref_parents)
    moved = [
        f"{n} (parent {mine[n]!r}, expected {theirs[n]!r})"
        for n in ref_names
        if n in mine and mine[n] != theirs[n]
    ]
    if moved:
        parts.append("different parents " + ", ".join(moved))
    return parts


def _joint_seed(seed: int, name: str) -> int:
    """A per-joint seed from the set seed and the joint name (stable across runs and n_jobs)."""
    digest = hashlib.sha256(f"{int(seed)}:{name}".encode()).digest()
    return int.from_bytes(digest[:4], "little") & 0x7FFFFFFF


def _strided(n: int, m: int) -> NDArray[np.int64]:
    """``m`` indices evenly strided over ``range(n)`` (all of them when ``n <= m``)."""
    if n <= m:
        return np.arange(n, dtype=np.int64)
    return (np.arange(m, dtype=np.int64) * n) // m


def _cleanup_rule() -> dict[str, Any]:
    """The temporal-evidence rule :func:`mocap_clean.cleanup.clean` applies to default-mode maps."""
    return {"temporal": TemporalRule().record(), "correct_novel": False}


def _jsonable(value: Any) -> Any:
    """Convert numpy scalars/arrays (and tuples) inside ``value`` to JSON types."""
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.floating):
        return float(value)
    if isinstance(value, Path):
        return str(value)
    return value


def _map_parameters(rm: Any) -> dict[str, Any]:
    """The map's constructor parameters as recorded in the manifest."""
    return _jsonable(rm.get_params())


# ------------------------------------------------------------------------------------ training
@dataclass
class _Task:
    name: str
    patterns: NDArray[np.float64]
    params: dict[str, Any]
    floor_rad: float
    groups: NDArray[np.int64] | None = None
    times: NDArray[np.float64] | None = None


def set_threshold(rm: Any, angle: float) -> None:
    """Set a fitted map's validity threshold to ``angle`` (radians of rotation).

    The paper-mode test of :class:`rigidmap.RigidMap` compares 4-D chords against
    ``_chord_threshold`` (``2·sin(angle/4)``, the chord of that rotation angle); both it and the
    public ``threshold_`` are set, and both are saved with the map.
    """
    rm.threshold_ = float(angle)
    boundary = getattr(rm, "boundary_", None)
    if boundary is not None:  # default mode: the local boundary's ε is the threshold
        boundary.set_epsilon(float(angle))
        boundary.calibration_["threshold_floor_deg"] = math.degrees(float(angle))
    if hasattr(rm, "_chord_threshold"):
        rm._chord_threshold = (
            float(2.0 * math.sin(float(angle) / 4.0)) if angle > 0 else float(angle)
        )


def _fit(task: _Task) -> tuple[str, Any, float]:
    """Train one joint's map (runs in a worker process or thread)."""
    from rigidmap import RigidMap

    t0 = time.perf_counter()
    rm = RigidMap(**task.params)
    rm.fit(task.patterns, groups=task.groups, times=task.times)
    if task.floor_rad > 0.0 and float(rm.threshold_) < task.floor_rad:
        set_threshold(rm, task.floor_rad)
    return task.name, rm, time.perf_counter() - t0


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


def _run_tasks(
    tasks: list[_Task], n_jobs: int | None, pool: str, progress: Progress | None
) -> Iterator[tuple[str, Any, float]]:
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
    if pool == "process":
        executor: cf.Executor = process_pool(n_jobs)  # one thread per training process
    else:
        executor = cf.ThreadPoolExecutor(max_workers=n_jobs)
    try:
        # Largest jobs first so the pool does not end on one long joint.
        order = sorted(tasks, key=lambda t: -len(t.patterns) * (t.floor_rad == 0.0))
        futures = {executor.submit(_fit, t): t.name for t in order}
        for done, fut in enumerate(cf.as_completed(futures), 1):
            out = fut.result()
            if progress is not None:
                progress(done, total, futures[fut])
            yield out
    except BaseException:
        executor.shutdown(wait=True, cancel_futures=True)  # do not train the rest for nothing
        raise
    executor.shutdown(wait=True)


# ----------------------------------------------------------------------------------- ModelSet
class ModelSet:
    """One :class:`rigidmap.RigidMap` per joint of one skeleton.

    Build it with :meth:`train` or :meth:`load`; use it with :func:`mocap_clean.cleanup.clean`.

    Attributes
    ----------
    skeleton : tuple of (tuple of str, tuple of int)
        Joint names and parent indices of the training skeleton.
    models : dict of str to JointModel
        The modelled joints, in skeleton order.
    manifest : dict
        What :meth:`save` writes as ``manifest.json``.
    """

    def __init__(
        self,
        skeleton: tuple[Sequence[str], Sequence[int]],
        models: Mapping[str, JointModel],
        manifest: Mapping[str, Any],
    ) -> None:
        names, parents = skeleton
        self.skeleton: tuple[tuple[str, ...], tuple[int, ...]] = (
            tuple(str(n) for n in names),
            tuple(int(p) for p in parents),
        )
        self.models: dict[str, JointModel] = dict(models)
        self.manifest: dict[str, Any] = dict(manifest)
        self.directory: Path | None = None

    # ------------------------------------------------------------------ access
    @property
    def joint_names(self) -> list[str]:
        """The modelled joints, in skeleton order."""
        return list(self.models)

    def __getitem__(self, joint: str) -> JointModel:
        try:
            return self.models[joint]
        except KeyError:
            raise MocapError(self._unknown_joint(joint), joint=joint) from None

    def __contains__(self, joint: object) -> bool:
        return joint in self.models

    def __len__(self) -> int:
        return len(self.models)

    def __repr__(self) -> str:
        return f"ModelSet({len(self.models)} joints of a {len(self.skeleton[0])}-joint skeleton)"

    def _unknown_joint(self, joint: str) -> str:
        if joint in self.skeleton[0]:
            skipped = self.manifest.get("skipped", {})
            why = skipped.get(joint, "excluded at training")
            return f"joint {joint!r} is not modelled ({why})"
        return (
            f"no joint named {joint!r} in the model; modelled joints: "
            f"{', '.join(self.joint_names[:8])}{', ...' if len(self.models) > 8 else ''}"
        )

    # ---------------------------------------------------------------- training
    @classmethod
    def train(
        cls,
        motions: Sequence[Motion],
        *,
        joints: Sequence[str] | None = None,
        exclude_root: bool = True,
        max_patterns: int = 20_000,
        method: str = "default",
        n_jobs: int | None = None,
        progress: Progress | None = None,
        seed: int = 0,
        pool: str = "auto",
        **map_params: Any,
    ) -> ModelSet:
        """Train one map per joint on the valid frames of ``motions``.

        Parameters
        ----------
        motions : sequence of Motion
            Training takes, all of one skeleton (same joint names and parents; joint order may differ).
        joints : sequence of str, optional
            Joints to model. Default: every joint, without the roots (parent ``-1``) when
            ``exclude_root``. Given explicitly, exactly these joints are modelled (``exclude_root`` is
            then not applied) and a joint without valid frames is an error.
        exclude_root : bool
            Leave out the root's global orientation (default).
        max_patterns : int
            Most training patterns per joint; more frames are evenly strided down to this many.
        method : {"default", "paper"}
            The maps' test/correction mode (see :class:`rigidmap.RigidMap`): ``"default"`` (the
            default, the project's mode) or ``"paper"`` (the published method). Default because
            on CMU 01_01→12_01 it flags 0.02 % of clean cells against paper's 15.6 % (recall 0.993
            against 0.963, ``benchmarks/eval_accuracy.py --real``). In ``"default"`` mode
            each map's local boundary is calibrated leaving out ±0.5 s of the same take around each
            held-out frame (take = index of the training motion, time = frame · frame_time).
        n_jobs : int, optional
            Joints trained at once (default: the number of CPUs). Results do not depend on it.
        progress : callable(done, total, joint), optional
            Called after each joint is trained.
        seed : int
            Seeds the maps (one derived seed per joint).
        pool : {"auto", "thread", "process", "serial"}
            How joints run in parallel. ``"auto"`` (default): threads when numba's threading layer
            allows concurrent kernel launches (tbb, omp), else spawned processes. Measured on
            2 busy cores, 8 CMU joints (1000 nodes, 10 epochs, 2752 frames), medians of 3: threads
            7.7 s, serial 12.8 s, spawned processes 22.8 s (each process imports and compiles the
            kernels first). Results are bitwise the same for every choice.
        **map_params
            Passed to :class:`rigidmap.RigidMap` (``layout``, ``n_nodes``, ``max_epochs``, ...).

        Returns
        -------
        ModelSet

        Raises
        ------
        SkeletonMismatchError
            If a motion's skeleton differs from the first one (the message names the file and joints).
        MocapError
            For no motions, an unknown joint, or a requested joint without valid frames.
        ConfigError
            For a map parameter :class:`rigidmap.RigidMap` rejects (unknown name, bad value).
        """
        motions = list(motions)
        if pool not in _POOLS:
            raise ConfigError(f"unknown pool {pool!r}; expected one of {', '.join(_POOLS)}")
        if not motions:
            raise MocapError("no training motions given")
        if max_patterns < 1:
            raise MocapError(f"max_patterns must be at least 1, got {max_patterns}")
        first = motions[0]
        names, parents = first.signature
        for m in motions[1:]:
            diff = _skeleton_differences(m.joint_names, m.parents, names, parents)
            if diff:
                raise SkeletonMismatchError(
                    f"skeleton differs from {first.name}: " + "; ".join(diff), file=m.path
                )
        if joints is None:
            chosen = [
                n for n, p in zip(names, parents, strict=True) if not (exclude_root and p < 0)
            ]
        else:
            chosen = []
            for j in joints:
                if j not in names:
                    raise MocapError(
                        f"no joint named {j!r} in the training skeleton "
                        f"({', '.join(names[:8])}{', ...' if len(names) > 8 else ''})",
                        file=first.path,
                        joint=j,
                    )
                if j not in chosen:
                    chosen.append(j)
            chosen.sort(key=names.index)

        if not chosen:
            raise MocapError(
                "no joints to model: every joint is a root (parent -1) and exclude_root is set; "
                "pass exclude_root=False or name the joints (angle files such as Plug-in-Gait "
                "store each joint angle as its own root)",
                file=first.path,
            )
        base_params = dict(map_params)
        base_params["method"] = method
        layout = str(base_params.get("layout", "superfib"))
        from rigidmap import RigidMap

        try:  # a bad map parameter is the user's error: say so before any work
            RigidMap(**base_params)
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"bad map parameter: {exc}") from None

        tasks: list[_Task] = []
        prepared: dict[str, dict[str, Any]] = {}
        skipped: dict[str, str] = {}
        for name in chosen:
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
            if len(q) == 0:
                reason = "no valid frames in the training files"
                if joints is not None:
                    raise MocapError(reason, file=first.path, joint=name)
                skipped[name] = reason
                continue
            q = Q.normalize(q)
            ref = Q.mean(q)
            q = Q.align_hemisphere(q, ref)
            spread = float(np.degrees(Q.angle(q, ref).max()))
            constant = spread < CONSTANT_SPREAD_DEG
            params = dict(base_params)
            params["seed"] = _joint_seed(seed, name)
            cap = max_patterns
            floor = 0.0
            if constant:
                cap = min(cap, CONSTANT_MAX_PATTERNS)
                floor = math.radians(CONSTANT_THRESHOLD_FLOOR_DEG)
                if layout in _SIZED_LAYOUTS:
                    params["n_nodes"] = min(int(params.get("n_nodes", 2000)), CONSTANT_MAX_NODES)
            keep = _strided(len(q), cap)
            patterns = np.ascontiguousarray(q[keep])
            # Take id and frame time of each pattern: the default mode's calibration leaves out
            # ±0.5 s blocks of the same take (frame_time · frame).
            tasks.append(_Task(name, patterns, params, floor, take_ids[keep], frame_times[keep]))
            prepared[name] = {
                "reference": ref,
                "training_frames": len(q),
                "patterns": len(patterns),
                "spread_deg": spread,
                "constant": constant,
                "threshold_floor_deg": math.degrees(floor),
                "seed": params["seed"],
                "params": params,
            }

        fitted: dict[str, tuple[Any, float]] = {}
        for name, rm, seconds in _run_tasks(tasks, n_jobs, pool, progress):
            fitted[name] = (rm, seconds)

        models: dict[str, JointModel] = {}
        joint_entries: dict[str, Any] = {}
        for k, name in enumerate(n for n in chosen if n in fitted):
            rm, seconds = fitted[name]
            info = prepared[name]
            summary = {
                "training_frames": info["training_frames"],
                "patterns": info["patterns"],
                "threshold_deg": math.degrees(float(rm.threshold_)),
                "epochs": int(getattr(rm, "n_epochs_", 0)),
                "converged": bool(getattr(rm, "converged_", False)),
                "seconds": round(float(seconds), 4),
                "spread_deg": info["spread_deg"],
                "constant": info["constant"],
                "threshold_floor_deg": info["threshold_floor_deg"],
            }
            fname = f"{k:03d}_{re.sub(r'[^A-Za-z0-9_.-]', '_', name)}.npz"
            jm = JointModel(
                name=name,
                index=names.index(name),
                reference=np.asarray(info["reference"], dtype=np.float64),
                map=rm,
                summary=summary,
                seed=int(info["seed"]),
                file=fname,
            )
            models[name] = jm
            joint_entries[name] = {
                "index": jm.index,
                "file": fname,
                "reference": jm.reference.tolist(),
                "layout": str(info["params"].get("layout", layout)),
                "method": method,
                "parameters": _map_parameters(rm),
                "threshold_rad": float(rm.threshold_),
                "threshold_deg": summary["threshold_deg"],
                "training_frames": info["training_frames"],
                "seed": jm.seed,
                "summary": summary,
            }
            boundary = getattr(rm, "boundary_", None)
            if boundary is not None:  # default mode: leave-out block, quantile, ε, cover
                joint_entries[name]["calibration"] = dict(boundary.calibration_)

        inputs = []
        for m in motions:
            entry: dict[str, Any] = {"file": m.name, "frames": m.n_frames, "sha256": None}
            if m.path is not None and Path(m.path).is_file():
                entry["sha256"] = file_sha256(m.path)
            inputs.append(entry)

        manifest = _jsonable(
            {
                "format_version": FORMAT_VERSION,
                "tool_version": __version__,
                "skeleton": {"names": list(names), "parents": list(parents)},
                "training": {
                    "exclude_root": exclude_root,
                    "joints": None if joints is None else list(chosen),
                    "max_patterns": max_patterns,
                    "method": method,
                    "seed": seed,
                    "subsampling": "evenly strided",
                    "map_params": dict(map_params),
                },
                "joints": joint_entries,
                "skipped": skipped,
                **({"cleanup": _cleanup_rule()} if method == "default" else {}),
                "inputs": inputs,
            }
        )
        return cls((names, parents), models, manifest)

    # ------------------------------------------------------------------- check
    def check(
        self,
        motion: Motion,
        joints: Sequence[str] | None = None,
        *,
        aliases: Mapping[str, str] | None = None,
    ) -> list[str]:
        """The modelled joints to clean in ``motion``.

        Parameters
        ----------
        motion : Motion
        joints : sequence of str, optional
            A subset of the modelled joints (model names; default: all of them).
        aliases : mapping of str to str, optional
            Motion joint name → model joint name, for takes that call a joint differently
            (CMU conversions call ``LFingers`` ``LeftHandIndex1``).

        Returns
        -------
        list of str
            Model joint names, in skeleton order. :meth:`joint_indices` gives their columns.

        Raises
        ------
        SkeletonMismatchError
            If the motion's skeleton differs from the model's (the message lists the joints).
        MocapError
            For a requested joint that is not modelled, or an alias of a joint the motion lacks.
        """
        names, parents = self.skeleton
        diff = _skeleton_differences(self._renamed(motion, aliases), motion.parents, names, parents)
        if diff:
            raise SkeletonMismatchError(
                "skeleton does not match the model: " + "; ".join(diff), file=motion.path
            )
        if joints is None:
            return self.joint_names
        out: list[str] = []
        for j in joints:
            if j not in self.models:
                raise MocapError(self._unknown_joint(j), file=motion.path, joint=j)
            if j not in out:
                out.append(j)
        return sorted(out, key=self.joint_names.index)

    @staticmethod
    def _renamed(motion: Motion, aliases: Mapping[str, str] | None) -> list[str]:
        if not aliases:
            return list(motion.joint_names)
        unknown = [a for a in aliases if a not in motion.joint_names]
        if unknown:
            raise MocapError(
                f"alias for a joint the motion does not have: {', '.join(unknown)}",
                file=motion.path,
                joint=unknown[0],
            )
        renamed = [aliases.get(n, n) for n in motion.joint_names]
        twice = sorted({n for n in renamed if renamed.count(n) > 1})
        if twice:
            raise MocapError(
                f"aliases give two joints the same name: {', '.join(twice)}",
                file=motion.path,
                joint=twice[0],
            )
        return renamed

    def joint_indices(
        self, motion: Motion, names: Sequence[str], *, aliases: Mapping[str, str] | None = None
    ) -> list[int]:
        """Column of each model joint ``names`` in ``motion`` (after ``aliases``)."""
        renamed = self._renamed(motion, aliases)
        return [renamed.index(n) for n in names]

    # -------------------------------------------------------------------- hash
    def config_hash(self) -> str:
        """A stable hash of the model: the manifest (without timings) and every map's arrays (hex sha256)."""
        h = hashlib.sha256()
        stable = copy.deepcopy(self.manifest)
        for entry in stable.get("joints", {}).values():  # timings differ from run to run
            entry.get("summary", {}).pop("seconds", None)
        h.update(json.dumps(stable, sort_keys=True, separators=(",", ":")).encode())
        for name, jm in self.models.items():
            h.update(name.encode())
            h.update(np.ascontiguousarray(jm.reference, dtype=np.float64).tobytes())
            for attr in ("positions_", "weights_"):
                arr = getattr(jm.map, attr, None)
                if arr is not None:
                    h.update(np.ascontiguousarray(arr, dtype=np.float64).tobytes())
            h.update(np.float64(jm.map.threshold_).tobytes())
        return h.hexdigest()

    # --------------------------------------------------------------- save/load
    def save(self, directory: str | os.PathLike[str], *, overwrite: bool = False) -> Path:
        """Write the model set as one folder (``manifest.json`` + one ``.npz`` per joint).

        The folder is written beside the target under a temporary name and renamed into place.

        Raises
        ------
        ModelError
            If the folder exists and ``overwrite`` is False, or it exists and is not a model folder
            (a folder that holds other files is never replaced), or its parent does not exist.
        """
        target = Path(directory)
        if target.exists():
            if not overwrite:
                raise ModelError(
                    "model folder exists; pass overwrite (--overwrite) to replace it", file=target
                )
            if not target.is_dir() or (
                any(target.iterdir()) and not (target / MANIFEST_NAME).is_file()
            ):
                raise ModelError(
                    "refusing to replace: exists and is not a model folder", file=target
                )
        if not target.parent.is_dir():
            raise ModelError(f"output folder {target.parent} does not exist", file=target)
        tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent))
        try:
            for jm in self.models.values():
                jm.map.save(tmp / jm.file)
            with open(tmp / MANIFEST_NAME, "w", encoding="utf-8") as fh:
                json.dump(self.manifest, fh, indent=1, sort_keys=False)
                fh.write("\n")
            if target.exists():
                old = Path(
                    tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".old", dir=target.parent)
                )
                os.replace(target, old / target.name)
                os.replace(tmp, target)
                shutil.rmtree(old, ignore_errors=True)
            else:
                os.replace(tmp, target)
        finally:
            if tmp.exists():
                shutil.rmtree(tmp, ignore_errors=True)
        self.directory = target
        return target

    @classmethod
    def load(cls, directory: str | os.PathLike[str]) -> ModelSet:
        """Read a model folder written by :meth:`save`.

        Raises
        ------
        ModelError
            For a missing folder or manifest, a manifest of another format version (the message names
            the folder and both versions), or a missing or damaged joint file (named).
        """
        from rigidmap import RigidMap

        folder = Path(directory)
        if not folder.is_dir():
            raise ModelError("model folder not found", file=folder)
        mpath = folder / MANIFEST_NAME
        if not mpath.is_file():
            raise ModelError(f"not a model folder: {MANIFEST_NAME} is missing", file=folder)
        try:
            manifest = json.loads(mpath.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise ModelError(f"cannot read the manifest: {exc}", file=mpath) from None
        if not isinstance(manifest, dict):
            raise ModelError("cannot read the manifest: not a JSON object", file=mpath)
        version = manifest.get("format_version")
        if version != FORMAT_VERSION:
            raise ModelError(
                f"model format version {version!r} is not supported (this tool reads version "
                f"{FORMAT_VERSION})",
                file=folder,
            )
        try:
            names = [str(n) for n in manifest["skeleton"]["names"]]
            parents = [int(p) for p in manifest["skeleton"]["parents"]]
            entries = manifest["joints"]
            if len(names) != len(parents) or not isinstance(entries, dict):
                raise ValueError("inconsistent skeleton")
        except (KeyError, TypeError, ValueError) as exc:
            raise ModelError(f"damaged manifest ({exc!r})", file=mpath) from None
        models: dict[str, JointModel] = {}
        for name, entry in entries.items():
            try:
                fname = str(entry["file"])
                reference = np.asarray(entry["reference"], dtype=np.float64).reshape(4)
                summary = dict(entry.get("summary", {}))
                jseed = int(entry.get("seed", 0))
                index = int(entry["index"])
            except (KeyError, TypeError, ValueError) as exc:
                raise ModelError(
                    f"damaged manifest entry for joint {name!r} ({exc!r})", file=mpath
                ) from None
            fpath = folder / fname
            if not fpath.is_file():
                raise ModelError("joint model file is missing", file=fpath, joint=name)
            try:
                rm = RigidMap.load(fpath)
            except Exception as exc:  # damaged npz: BadZipFile, OSError, KeyError, ValueError ...
                raise ModelError(
                    f"cannot load the joint model: {exc}", file=fpath, joint=name
                ) from None
            models[name] = JointModel(name, index, reference, rm, summary, jseed, fname)
        ms = cls((names, parents), models, manifest)
        ms.directory = folder
        return ms
