"""Per-joint model sets: one :class:`rigidmap.RigidMap` per joint, trained on recordings known to be good.

A :class:`ModelSet` is trained from motions that share one skeleton, saved as one folder
(``manifest.json`` plus one ``.npz`` per joint) and loaded back to clean other takes of that skeleton
(:func:`mocap_clean.cleanup.clean`). How each joint's map is trained (the method's estimator,
nearly constant joints, subsampling, seeds, the worker pool) is in :mod:`mocap_clean.training`.
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import json
import math
import os
import re
import shutil
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from rigidmap import quaternion as Q
from rigidmap.temporal import TemporalRule

from . import __version__
from .errors import ConfigError, MocapError, ModelError, SkeletonMismatchError
from .io import read_motion
from .io.atomic import folder_mode
from .io.hashing import file_sha256
from .motion import Motion
from .training import (
    CONSTANT_MAX_NODES,
    CONSTANT_MAX_PATTERNS,
    CONSTANT_SPREAD_DEG,
    CONSTANT_THRESHOLD_FLOOR_DEG,
    METHODS,
    POOLS,
    JointTask,
    Progress,
    build_map,
    canonical_method,
    joint_frames,
    joint_seed,
    joint_task,
    run_tasks,
    set_threshold,
    warm_kernels,
)

if TYPE_CHECKING:
    from rigidmap import RigidMap

__all__ = [
    "CONSTANT_MAX_NODES",
    "CONSTANT_MAX_PATTERNS",
    "CONSTANT_SPREAD_DEG",
    "CONSTANT_THRESHOLD_FLOOR_DEG",
    "FORMAT_VERSION",
    "JointModel",
    "METHODS",
    "ModelSet",
    "build_map",
    "canonical_method",
    "set_threshold",
]

#: Version of the model folder layout (``manifest.json`` + ``.npz`` per joint).
FORMAT_VERSION = 1
MANIFEST_NAME = "manifest.json"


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
        The fitted map (its ``threshold_`` is in radians); composed with a local boundary for the
        ``"local"`` method.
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
    map: RigidMap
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
    *,
    alias_hint: bool = False,
) -> list[str]:
    """Describe how skeleton (names, parents) differs from the reference one; empty when equal.

    Joint order does not matter: joints are matched by name and compared by their parent's name.
    A few differences are listed by name; many (another skeleton altogether) are counted, as
    ``26 of 31 joints differ (21 missing, 5 with another parent; 1 extra)``, with a few examples.
    """
    missing = [n for n in ref_names if n not in set(names)]
    extra = [n for n in names if n not in set(ref_names)]
    mine = _parent_names(names, parents)
    theirs = _parent_names(ref_names, ref_parents)
    moved = [n for n in ref_names if n in mine and mine[n] != theirs[n]]
    if len(missing) + len(extra) + len(moved) > _LISTED_DIFFERENCES:
        counts = [f"{len(missing)} missing"] if missing else []
        if moved:
            counts.append(f"{len(moved)} with another parent")
        text = (
            f"{len(missing) + len(moved)} of {len(ref_names)} joints differ ({', '.join(counts)}"
            + (f"; {len(extra)} extra" if extra else "")
            + ")"
        )
        examples = (missing or moved)[:3]
        return [text + f", e.g. {', '.join(examples)}" if examples else text]
    parts = []
    if missing:
        parts.append("missing " + ", ".join(missing))
    if extra:
        parts.append("extra " + ", ".join(extra))
    if moved:
        parts.append(
            "different parents "
            + ", ".join(f"{n} (parent {mine[n]!r}, expected {theirs[n]!r})" for n in moved)
        )
    if alias_hint and missing and len(missing) == len(extra):
        # Most often the same joints under other names: say how to map them.
        hint = " ".join(f"--alias {e}={m}" for e, m in zip(extra, missing, strict=True))
        parts[-1] += f" (the same joints under other names? {hint})"
    return parts


#: Above this many differing joints a skeleton mismatch is counted rather than listed.
_LISTED_DIFFERENCES = 6


def _cleanup_rule() -> dict[str, Any]:
    """The temporal-evidence rule :func:`mocap_clean.cleanup.clean` applies to local-method maps."""
    return {"temporal": TemporalRule().record(), "correct_novel": False}


def _jsonable(value: Any) -> Any:
    """Convert numpy scalars/arrays, tuples and dataclasses (a rule's constants) inside ``value``
    to JSON types."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return _jsonable(dataclasses.asdict(value))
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


def _map_parameters(rm: RigidMap) -> dict[str, Any]:
    """The map's constructor parameters as recorded in the manifest (the boundary's as a dict)."""
    params = rm.get_params()
    if params.get("map_patterns", 0) is None:  # weights trained on every pattern: as before
        del params["map_patterns"]
    boundary = params.pop("boundary")
    params["boundary"] = None if boundary is None else boundary.get_params()
    return _jsonable(params)


def _chosen_joints(first: Motion, joints: Sequence[str] | None, exclude_root: bool) -> list[str]:
    """The joints to model, in skeleton order (see :meth:`ModelSet.train`)."""
    names, parents = first.signature
    if joints is None:
        chosen = [n for n, p in zip(names, parents, strict=True) if not (exclude_root and p < 0)]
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
            "no joints to model: every joint is a root (parent -1) and roots are left out; "
            "pass --include-root (exclude_root = false in a pipeline, exclude_root=False in "
            "Python) or name the joints (angle files such as Plug-in-Gait "
            "store each joint angle as its own root)",
            file=first.path,
        )
    return chosen


def _joint_model(
    name: str,
    index: int,
    rm: RigidMap,
    seconds: float,
    info: dict[str, Any],
    method: str,
    fname: str,
) -> tuple[JointModel, dict[str, Any]]:
    """One trained joint: its :class:`JointModel` and its entry in the manifest."""
    summary = {
        "training_frames": info["training_frames"],
        "patterns": info["patterns"],
        "threshold_deg": math.degrees(float(rm.threshold_)),
        "epochs": int(rm.n_epochs_),
        "converged": bool(rm.converged_),
        "seconds": round(float(seconds), 4),
        "spread_deg": info["spread_deg"],
        "constant": info["constant"],
        "threshold_floor_deg": info["threshold_floor_deg"],
    }
    jm = JointModel(
        name=name,
        index=index,
        reference=np.asarray(info["reference"], dtype=np.float64),
        map=rm,
        summary=summary,
        seed=int(info["seed"]),
        file=fname,
    )
    entry = {
        "index": jm.index,
        "file": fname,
        "reference": jm.reference.tolist(),
        "layout": str(info["params"].get("layout", "superfib")),
        "method": method,
        "parameters": _map_parameters(rm),
        "threshold_rad": float(rm.threshold_),
        "threshold_deg": summary["threshold_deg"],
        "training_frames": info["training_frames"],
        "seed": jm.seed,
        "summary": summary,
    }
    if rm.boundary_ is not None:  # the local method: leave-out block, quantile, ε, cover
        entry["calibration"] = dict(rm.boundary_.calibration_)
    return jm, entry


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
        motions: Sequence[Motion | str | os.PathLike[str]],
        *,
        joints: Sequence[str] | None = None,
        exclude_root: bool = True,
        max_patterns: int = 20_000,
        method: str = "local",
        n_jobs: int | None = None,
        progress: Progress | None = None,
        seed: int = 0,
        pool: str = "auto",
        **map_params: Any,
    ) -> ModelSet:
        """Train one map per joint on the valid frames of ``motions``.

        Parameters
        ----------
        motions : sequence of Motion, or of paths of motion files (read with ``read_motion``)
            Training takes, all of one skeleton (same joint names and parents; joint order may differ).
        joints : sequence of str, optional
            Joints to model. Default: every joint, without the roots (parent ``-1``) when
            ``exclude_root``. Given explicitly, exactly these joints are modelled (``exclude_root`` is
            then not applied) and a joint without valid frames is an error.
        exclude_root : bool
            Leave out the root's global orientation (default).
        max_patterns : int
            Most training patterns per joint; more frames are evenly strided down to this many.
        method : {"local", "paper"}
            How the maps test and correct (:func:`build_map`): ``"local"`` (the default: each map
            composed with a local boundary) or ``"paper"`` (the published method); ``"default"``
            is read as ``"local"``. The local method is the default because it flags far fewer
            clean cells at a higher recall (docs/tuning.md, section "Methods on real captures").
            Its boundaries are calibrated leaving out ±0.5 s of the same take around each
            held-out frame (take = index of the training motion, time = frame · frame_time).
        n_jobs : int, optional
            Joints trained at once (default: the number of CPUs). Results do not depend on it.
        progress : callable(done, total, joint), optional
            Called after each joint is trained.
        seed : int
            Seeds the maps (one derived seed per joint).
        pool : {"auto", "thread", "process", "serial"}
            How joints run in parallel. ``"auto"`` (default): threads when numba's threading layer
            allows concurrent kernel launches (tbb, omp), else spawned processes (slower: each
            imports and compiles the kernels first; docs/tuning.md, section "Training pools").
            Results are bitwise the same for every choice.
        **map_params
            Passed to the estimator (:func:`build_map`): :class:`rigidmap.RigidMap` parameters
            (``layout``, ``n_nodes``, ``max_epochs``, ...) and, for ``"local"``, those of
            :class:`rigidmap.boundary.LocalBoundary` (``k``, ``quantile``, ...). The local
            method's map defaults to 250 nodes and 10 epochs, its weights trained on at most 1,000
            of the patterns (:data:`mocap_clean.training.LOCAL_MAP_DEFAULTS`; its test and correction do not use
            the map, which only gives the node coverage), the paper's to
            :class:`rigidmap.RigidMap`'s 2,000 nodes and 30 epochs. Each joint's manifest entry
            records the parameters its map was trained with (``parameters``).

        Returns
        -------
        ModelSet

        Raises
        ------
        SkeletonMismatchError
            If a motion's skeleton differs from the first one (the message names the file and joints).
        MocapError
            For no motions, an unknown joint, or a requested joint without valid frames (and
            for a path that cannot be read).
        TypeError
            For an item that is neither a Motion nor a path.
        ConfigError
            For a map parameter :class:`rigidmap.RigidMap` rejects (unknown name, bad value).
        """
        motions = [_as_motion(m) for m in motions]
        if pool not in POOLS:
            raise ConfigError(f"unknown pool {pool!r}; expected one of {', '.join(POOLS)}")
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
        chosen = _chosen_joints(first, joints, exclude_root)
        method = canonical_method(method)
        base_params = dict(map_params)
        try:  # a bad map parameter is the user's error: say so before any work
            build_map(method, **base_params)
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"bad map parameter: {exc}") from None

        tasks: list[JointTask] = []
        prepared: dict[str, dict[str, Any]] = {}
        skipped: dict[str, str] = {}
        for name in chosen:
            q, take_ids, frame_times = joint_frames(motions, name)
            if len(q) == 0:
                reason = "no valid frames in the training files"
                if joints is not None:
                    raise MocapError(reason, file=first.path, joint=name)
                skipped[name] = reason
                continue
            params = {**base_params, "seed": joint_seed(seed, name)}
            task, prepared[name] = joint_task(
                name, q, take_ids, frame_times, method, params, max_patterns
            )
            tasks.append(task)

        fitted: dict[str, tuple[Any, float]] = {}
        for name, rm, seconds in run_tasks(tasks, n_jobs, pool, progress):
            fitted[name] = (rm, seconds)
        warm_kernels([rm for rm, _ in fitted.values()])

        models: dict[str, JointModel] = {}
        joint_entries: dict[str, Any] = {}
        for k, name in enumerate(n for n in chosen if n in fitted):
            rm, seconds = fitted[name]
            fname = f"{k:03d}_{re.sub(r'[^A-Za-z0-9_.-]', '_', name)}.npz"
            models[name], joint_entries[name] = _joint_model(
                name, names.index(name), rm, seconds, prepared[name], method, fname
            )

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
                **({"cleanup": _cleanup_rule()} if method == "local" else {}),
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
        diff = _skeleton_differences(
            self._renamed(motion, aliases), motion.parents, names, parents, alias_hint=True
        )
        if diff:
            model = f" {self.directory}" if self.directory is not None else ""
            if len(diff) == 1 and " joints differ " in diff[0]:
                raise SkeletonMismatchError(
                    f"the model{model} is for another skeleton: {diff[0]}", file=motion.path
                )
            raise SkeletonMismatchError(
                f"skeleton does not match the model{model}: " + "; ".join(diff), file=motion.path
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
        os.chmod(tmp, folder_mode())  # a model folder for the user's group as any folder they make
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


def _as_motion(item: object) -> Motion:
    """A training take: a Motion as it is, a path read with :func:`read_motion`."""
    if isinstance(item, Motion):
        return item
    if isinstance(item, (str, os.PathLike)):
        return read_motion(item)
    raise TypeError(
        f"ModelSet.train takes Motions or paths of motion files, got {type(item).__name__}"
    )
