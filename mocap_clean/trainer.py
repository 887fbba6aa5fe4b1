"""The training step on its own: train a model folder from motion files (:func:`train_model`,
what the CLI's ``train`` command and a pipeline's ``[train]`` run), skipping the work when the
folder already holds a model of the same files and settings."""

from __future__ import annotations

import inspect
import json
import os
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .errors import ConfigError, ModelError
from .io import normalise_read_options, read_motion
from .io.atomic import check_not_input, check_writable_folder
from .io.discovery import InputFile, discover_inputs
from .io.hashing import file_sha256
from .models import MANIFEST_NAME, ModelSet, build_map, canonical_method
from .motion import FrameRange
from .progress import FileProgress, JointProgress

__all__ = ["TrainResult", "map_parameter_names", "train_model"]


def _stored_method(value: Any) -> Any:
    """A method name as an earlier model manifest recorded it, under its current name."""
    try:
        return canonical_method(str(value))
    except ConfigError:
        return value


@dataclass
class TrainResult:
    """What :func:`train_model` did.

    Attributes
    ----------
    model_dir : Path
    models : ModelSet or None
        None in a dry run.
    status : str
        ``"trained"``, ``"up to date"`` (an existing model from the same inputs and settings was
        kept) or ``"planned"`` (dry run).
    files : list of str
        The training files.
    seconds : float
    """

    model_dir: Path
    models: Any
    status: str
    files: list[str]
    seconds: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        """A JSON-serialisable description (the CLI's ``--json`` output)."""
        joints: dict[str, Any] = {}
        if self.models is not None:
            for name in self.models.joint_names:
                jm = self.models[name]
                joints[name] = {
                    "threshold_deg": round(float(jm.threshold_deg), 6),
                    "training_frames": jm.summary.get("training_frames"),
                    "patterns": jm.summary.get("patterns"),
                    "epochs": jm.summary.get("epochs"),
                    "converged": jm.summary.get("converged"),
                }
        return {
            "model": str(self.model_dir),
            "status": self.status,
            "files": self.files,
            "joints": joints,
            "skipped_joints": dict(self.models.manifest.get("skipped", {})) if self.models else {},
            "seconds": round(self.seconds, 3),
        }


def map_parameter_names() -> list[str]:
    """Keyword parameters of :class:`rigidmap.RigidMap` a model may set (``seed`` is set per
    model set, the ``boundary`` by the method)."""
    from rigidmap import RigidMap  # imported here: the estimators load numba kernels

    names = [
        p.name
        for p in inspect.signature(RigidMap).parameters.values()
        if p.kind is inspect.Parameter.KEYWORD_ONLY
    ]
    return [n for n in names if n not in ("method", "seed", "boundary")]


def _check_map_parameters(params: Mapping[str, Any], method: str) -> None:
    """Build one map with these parameters: a bad value fails here, before any file is read."""
    try:
        build_map(method, **params)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"bad map parameters: {' '.join(str(exc).split())}") from None


def _read_all(
    files: Sequence[InputFile],
    read_options: Mapping[str, Mapping[str, Any]],
    progress: bool,
    frames: FrameRange | None = None,
) -> list[Any]:
    motions = []
    with FileProgress(progress and len(files) > 1, len(files), "reading") as bar:
        for f in files:
            m = read_motion(f.path, **dict(read_options.get(f.path.suffix.lower(), {})))
            motions.append(m if frames is None else m.select_frames(frames.indices(m)))
            bar.advance(f.label)
    return motions


def _training_joints(
    motions: Sequence[Any],
    joints: Sequence[str] | None,
    exclude: Sequence[str],
    exclude_root: bool,
) -> list[str] | None:
    """The joints to model: None (the model set's default) unless ``exclude`` narrows it."""
    if not exclude:
        return list(joints) if joints else None
    first = motions[0]
    unknown = [j for j in exclude if j not in first.joint_names]
    if unknown:
        raise ConfigError(
            f"cannot exclude {', '.join(map(repr, unknown))}: not in the skeleton of {first.name}"
        )
    if joints:
        return [j for j in joints if j not in set(exclude)]
    # The default set minus the excluded joints; joints never seen (all gaps) are left out here
    # as the default set would skip them.
    chosen = []
    for i, name in enumerate(first.joint_names):
        if name in exclude or (exclude_root and first.parents[i] < 0):
            continue
        if any(m.valid[:, m.joint_index(name)].any() for m in motions):
            chosen.append(name)
    if not chosen:
        raise ConfigError("no joint left to model after the exclusions")
    return chosen


def _training_settings(
    joints: Sequence[str] | None,
    exclude_root: bool,
    max_patterns: int,
    method: str,
    seed: int,
    map_params: Mapping[str, Any],
    frames: str | None = None,
) -> dict[str, Any]:
    settings = {
        "exclude_root": bool(exclude_root),
        "joints": None if joints is None else sorted(joints),
        "max_patterns": int(max_patterns),
        "method": method,
        "seed": int(seed),
        "map_params": dict(map_params),
    }
    if frames is not None:  # only when set: models trained on whole takes keep their settings
        settings["frames"] = frames
    return json.loads(json.dumps(settings, sort_keys=True, default=str))


def _model_is_up_to_date(model_dir: Path, hashes: Sequence[str], settings: Mapping[str, Any]):
    """The existing model when it was trained on exactly these files with these settings."""
    if not (model_dir / MANIFEST_NAME).is_file():
        return None
    try:
        models = ModelSet.load(model_dir)
    except ModelError:
        return None
    manifest = models.manifest
    stored_hashes = sorted(str(e.get("sha256")) for e in manifest.get("inputs", []))
    training = manifest.get("training", {})
    stored = _training_settings(
        training.get("joints"),
        training.get("exclude_root", True),
        training.get("max_patterns", -1),
        _stored_method(training.get("method", "")),
        training.get("seed", -1),
        training.get("map_params", {}),
        training.get("frames"),
    )
    if stored_hashes == sorted(hashes) and stored == dict(settings):
        return models
    return None


def train_model(
    inputs: Iterable[str | os.PathLike[str]],
    model_dir: str | os.PathLike[str],
    *,
    joints: Sequence[str] | None = None,
    exclude: Sequence[str] = (),
    exclude_root: bool = True,
    method: str = "local",
    max_patterns: int = 20_000,
    seed: int = 0,
    map_params: Mapping[str, Any] | None = None,
    jobs: int | None = None,
    overwrite: bool = False,
    reuse: bool = False,
    dry_run: bool = False,
    progress: bool = True,
    recursive: bool = True,
    read_options: Mapping[str, Mapping[str, Any]] | None = None,
    frames: FrameRange | None = None,
) -> TrainResult:
    """Read the training files, train one map per joint and save the model folder.

    Parameters
    ----------
    inputs : iterable of path
        Files and folders of recordings known to be good (one skeleton).
    model_dir : path
        The model folder to write (missing parent folders are created).
    joints, exclude : sequence of str
        Model exactly ``joints`` (default all, without the root when ``exclude_root``), minus
        ``exclude``.
    method : {"local", "paper"}
        The maps' method (``"default"`` is read as ``"local"``); with ``max_patterns`` and
        ``seed``, passed to :meth:`ModelSet.train`.
    max_patterns, seed
        Passed to :meth:`ModelSet.train`.
    map_params : mapping, optional
        :class:`rigidmap.RigidMap` parameters (``layout``, ``n_nodes``, ``max_epochs``, ...).
    jobs : int, optional
        Joints trained at once (default: one per CPU; 1 trains in this process).
    overwrite : bool
        Replace an existing model folder.
    reuse : bool
        Keep an existing model trained on the same files (by hash) with the same settings instead
        of training again (pipelines do this so a re-run is cheap).
    dry_run : bool
        Read nothing, train nothing, write nothing: only check the inputs.
    read_options : mapping, optional
        Reader keyword arguments per suffix (``{".c3d": {"kind": "angles"}}``).
    frames : FrameRange, optional
        Train on this range of each file's frames only (the good part of a take); recorded in
        the model's manifest (``training.frames``).

    Raises
    ------
    MocapError
        For a missing or unreadable input, skeletons that differ, bad parameters, a range that
        holds no frame of a file, an existing model folder without ``overwrite``, or a model
        folder that cannot be written.
    """
    t0 = time.perf_counter()
    target = Path(model_dir)
    method = canonical_method(method)
    options = normalise_read_options(read_options)
    params = dict(map_params or {})
    allowed = map_parameter_names()
    unknown = [k for k in params if k not in allowed]
    if unknown:
        raise ConfigError(
            f"unknown map parameter(s) {', '.join(unknown)}; expected some of {', '.join(allowed)}"
        )
    _check_map_parameters(params, method)
    files = discover_inputs(inputs, recursive=recursive, exclude=[target])
    check_not_input(target, [f.path for f in files])
    labels = [f.label for f in files]
    if target.exists() and not target.is_dir():
        raise ModelError("model path exists and is not a folder", file=target)
    check_writable_folder(target, what="model folder", beside=True)
    if dry_run:
        return TrainResult(target, None, "planned", labels, time.perf_counter() - t0)

    hashes = [file_sha256(f.path) for f in files]
    motions: list[Any] | None = None
    if exclude:  # the joint list depends on the skeleton: read first
        motions = _read_all(files, options, progress, frames)
    chosen = _training_joints(motions or [], joints, exclude, exclude_root)
    span = None if frames is None else frames.record()
    settings = _training_settings(chosen, exclude_root, max_patterns, method, seed, params, span)
    if reuse and not overwrite and target.exists():
        existing = _model_is_up_to_date(target, hashes, settings)
        if existing is not None:
            return TrainResult(target, existing, "up to date", labels, time.perf_counter() - t0)
    if motions is None:
        motions = _read_all(files, options, progress, frames)
    if target.exists() and not overwrite:
        raise ModelError(
            "model folder exists"
            + (" and was trained on other files or settings" if reuse else "")
            + "; pass --overwrite to replace it",
            file=target,
        )

    with JointProgress(progress) as bar:
        models = ModelSet.train(
            motions,
            joints=chosen,
            exclude_root=exclude_root,
            max_patterns=max_patterns,
            method=method,
            seed=seed,
            n_jobs=jobs,
            progress=bar.callback,
            **params,
        )
    if span is not None:
        models.manifest.setdefault("training", {})["frames"] = span
    target.parent.mkdir(parents=True, exist_ok=True)
    models.save(target, overwrite=overwrite)
    return TrainResult(target, models, "trained", labels, time.perf_counter() - t0)
