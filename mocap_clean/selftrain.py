"""Self-training: clean a folder with models trained on the folder itself, no curated takes.

A folder from one session is mostly good motion with glitches somewhere in some takes. Its takes
are the training set, under two rules that keep a take's own glitches from teaching the model:

* **Held out.** Each take is cleaned by a model that did not see it: the takes of one skeleton are
  split into ``folds`` folds (round robin in path order; leave-one-take-out when there are no more
  takes than folds) and the takes of fold *i* are cleaned by the model trained on the other
  folds. A skeleton with one take is split into ``time_folds`` stretches of its own time (or
  interleaved blocks of ``block_s`` seconds), each cleaned by the model trained on the others.
* **Glitches left out.** Frames the temporal evidence marks as glitches are not trained on:
  first what the tracks alone mark (``leave_out``: every excursion of
  :func:`rigidmap.temporal.excursions` and every left/right swap, by default); then, round after
  round, the cells the held-out models corrected. A round
  trains the fold models again on what is left; the rounds stop when a round leaves out fewer
  new cells than ``min_gain`` of the training cells, or after ``max_rounds``.

The model of the whole folder (every take, its glitches left out) is saved for reuse
(``mocap-clean clean ... --model OUT/model``); the fold models that cleaned the takes are saved in
its ``folds/`` folder. A later :func:`self_clean` into the same folder with the same takes (by
content) and settings (:func:`training_key`) reuses them instead of training again.
:func:`self_train` does the training on motions in memory; :func:`self_clean` does it for files
and cleans them with :func:`mocap_clean.batch.clean_batch`.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rigidmap.temporal import TemporalRule, excursions, swapped_frames

from . import __version__
from .batch import BatchResult, check_blocked, clean_batch
from .cleanup import CleanResult, clean_stretches
from .errors import ConfigError, MocapError
from .io import normalise_read_options, read_motion
from .io.discovery import discover_inputs
from .io.hashing import file_sha256
from .models import MANIFEST_NAME, ModelSet
from .motion import Motion, mirror_pairs

__all__ = [
    "LEAVE_OUT",
    "SelfCleanResult",
    "fold_stretches",
    "fold_training_takes",
    "SelfTrained",
    "SelfTraining",
    "self_clean",
    "self_train",
    "skeleton_key",
    "temporal_glitches",
    "training_key",
]


#: What :func:`temporal_glitches` may mark (:attr:`SelfTraining.leave_out`).
LEAVE_OUT = ("excursions", "back", "none")


@dataclass(frozen=True)
class SelfTraining:
    """How a folder trains on itself (:func:`self_train`).

    Each default was chosen by measurement (docs/accuracy.md, "Self-trained cleaning").
    """

    #: Folds of takes (a take is cleaned by the model of the other folds); fewer takes: one each.
    #: Two keep the whole run within 3x of training once (benchmarks/bench_selftrain.py).
    folds: int = 2
    #: Folds of its own time a skeleton's only take is split into.
    time_folds: int = 2
    #: A lone take's folds as interleaved blocks of about this many seconds (block ``i`` in
    #: fold ``i mod time_folds``), so every fold model sees a part of every move; None: one
    #: contiguous stretch per fold. Blocks of 0.5 and 1 s flagged more clean cells than halves
    #: on the lone Theia take (docs/accuracy.md), so None.
    block_s: float | None = None
    #: What the tracks alone leave out of training before the first round: ``"excursions"``
    #: (every excursion and swap), ``"back"`` (the excursions that jump back, and swaps) or
    #: ``"none"``.
    leave_out: str = "excursions"
    #: Most rounds of training the fold models (each leaves out what the previous one corrected).
    max_rounds: int = 2
    #: Another round only when the last one left out more new cells than this share of them.
    min_gain: float = 0.001

    def __post_init__(self) -> None:
        for name, low in (("folds", 2), ("time_folds", 2), ("max_rounds", 1)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise ConfigError(
                    f"self-training {name} must be an integer >= {low}, got {value!r}"
                )
        if not (isinstance(self.min_gain, (int, float)) and 0.0 <= self.min_gain < 1.0):
            raise ConfigError(f"self-training min_gain must be in [0, 1), got {self.min_gain!r}")
        if self.leave_out not in LEAVE_OUT:
            raise ConfigError(
                f"self-training leave_out must be one of {', '.join(LEAVE_OUT)}, "
                f"got {self.leave_out!r}"
            )
        if self.block_s is not None and not (
            isinstance(self.block_s, (int, float))
            and not isinstance(self.block_s, bool)
            and np.isfinite(self.block_s)
            and self.block_s > 0
        ):
            raise ConfigError(
                "self-training block_s must be a number of seconds > 0 or None, "
                f"got {self.block_s!r}"
            )


@dataclass
class SelfTrained:
    """What :func:`self_train` returns for the takes of one skeleton.

    Attributes
    ----------
    models : ModelSet or None
        Trained on every take, the left-out cells excluded: the model to reuse (None when not
        asked for).
    folds : list of ModelSet
        The held-out models; ``stretches[i]`` says which cleans what of take ``i``.
    stretches : list of list of (int, int, int)
        Per take: ``(fold, start, stop)`` stretches of frames covering the take.
    excluded : list of ndarray of bool, shape (n_frames, n_joints)
        Per take: the cells left out of the last fits (gaps not counted).
    rounds : int
        Rounds of fold training done.
    left_out : list of int
        Cells left out before each round (the first: the temporal evidence alone).
    seconds : float
    names : list of str
        The takes' names (``Motion.name``).
    """

    models: ModelSet | None
    folds: list[ModelSet]
    stretches: list[list[tuple[int, int, int]]]
    excluded: list[np.ndarray]
    rounds: int
    left_out: list[int]
    seconds: float = 0.0
    names: list[str] = field(default_factory=list)

    def clean(self, index: int, motion: Motion, **options: Any) -> CleanResult:
        """Clean ``motion``, take ``index`` of the training (or an edited copy of it, same
        frames), with the fold models that did not see it
        (:func:`mocap_clean.cleanup.clean_stretches`; ``options`` go to :func:`clean`)."""
        return clean_stretches(
            motion, [(self.folds[f], a, b) for f, a, b in self.stretches[index]], **options
        )

    def record(self, settings: SelfTraining) -> dict[str, Any]:
        """What a model manifest records of the self-training."""
        return {
            "settings": dataclasses.asdict(settings),
            "folds": len(self.folds),
            "rounds": self.rounds,
            "left_out_cells": list(self.left_out),
            "takes": [
                {"take": name, "stretches": [[int(f) + 1, int(a), int(b)] for f, a, b in s]}
                for name, s in zip(
                    self.names or [""] * len(self.stretches), self.stretches, strict=True
                )
            ],
        }


def skeleton_key(motion: Motion) -> tuple[tuple[str, str | None], ...]:
    """A skeleton's signature without its joint order: sorted (joint, parent joint) names
    (:meth:`ModelSet.train` matches joints by name, so takes listing them in another order
    share a model)."""
    names, parents = motion.signature
    return tuple(
        sorted((n, names[p] if p >= 0 else None) for n, p in zip(names, parents, strict=True))
    )


def temporal_glitches(
    motion: Motion, rule: TemporalRule = TemporalRule(), which: str = "excursions"
) -> np.ndarray:
    """Cells that the tracks alone mark as possible glitches, without a model.

    ``which="excursions"``: every excursion of :func:`rigidmap.temporal.excursions` (a piece of a
    track that leaves it through a jump) and both joints of every left/right swap
    (:func:`swapped_frames`); some of them are fast real motion. ``"back"``: only the
    excursions that jump back (two strong jumps, the second undoing the first: evidence on both
    sides) and the swaps. ``"none"``: nothing.

    Returns
    -------
    ndarray of bool, shape (n_frames, n_joints)
    """
    if which not in LEAVE_OUT:
        raise ValueError(f"which must be one of {', '.join(LEAVE_OUT)}, got {which!r}")
    out = np.zeros((motion.n_frames, motion.n_joints), dtype=bool)
    if which == "none":
        return out
    present = motion.valid & np.isfinite(motion.quaternions).all(axis=-1)
    ft = float(motion.frame_time)
    for j in range(motion.n_joints):
        rows = np.flatnonzero(present[:, j])
        if rows.size < 2:
            continue
        exc = excursions(motion.quaternions[rows, j], rows, ft, rule=rule)
        keep = exc.group >= 0
        if which == "back":
            keep &= exc.back[np.maximum(exc.group, 0)] if exc.back.size else False
        out[rows[keep], j] = True
    for a, b in mirror_pairs(motion.joint_names):
        rows = np.flatnonzero(present[:, a] & present[:, b])
        if rows.size < 2:
            continue
        sw = swapped_frames(
            motion.quaternions[rows, a], motion.quaternions[rows, b], rows, rule=rule
        )
        out[rows[sw], a] = out[rows[sw], b] = True
    return out


def _corrected_cells(result: CleanResult, motion: Motion) -> np.ndarray:
    """The cells ``result`` corrected, as a mask of shape (n_frames, n_joints) of ``motion``."""
    table = result.frames
    n_j = len(table) // max(motion.n_frames, 1)
    cols = [motion.joint_index(n) for n in table["joint"].iloc[:n_j]]
    out = np.zeros((motion.n_frames, motion.n_joints), dtype=bool)
    out[:, cols] = table["corrected"].to_numpy().reshape(motion.n_frames, n_j)
    return out


def _without(motion: Motion, cells: np.ndarray) -> Motion:
    """The motion with ``cells`` marked as gaps: never trained on."""
    return dataclasses.replace(motion, valid=motion.valid & ~cells)


def fold_stretches(
    motions: Sequence[Motion], settings: SelfTraining
) -> list[list[tuple[int, int, int]]]:
    """Per take, its (fold, start, stop) stretches: folds of takes, or of a lone take's time."""
    if len(motions) == 1:
        n = motions[0].n_frames
        k = max(1, min(settings.time_folds, n // 2))
        blocks = k
        if settings.block_s is not None:
            per = max(1, round(settings.block_s / float(motions[0].frame_time)))
            blocks = max(k, min(n // 2, round(n / per)))
        edges = np.linspace(0, n, blocks + 1).round().astype(int)
        return [[(i % k, int(edges[i]), int(edges[i + 1])) for i in range(blocks)]]
    k = min(settings.folds, len(motions))
    return [[(i % k, 0, m.n_frames)] for i, m in enumerate(motions)]


def fold_training_takes(
    motions: Sequence[Motion],
    excluded: Sequence[np.ndarray],
    stretches: Sequence[Sequence[tuple[int, int, int]]],
    fold: int,
) -> list[Motion]:
    """The training takes of one fold model: every stretch of the other folds, left-out cells
    excluded."""
    out = []
    for m, ex, st in zip(motions, excluded, stretches, strict=True):
        held = ex.copy()
        for f, a, b in st:
            if f == fold:
                held[a:b] = True
        if not held.all():
            out.append(_without(m, held))
    return out


def self_train(
    motions: Sequence[Motion],
    *,
    settings: SelfTraining = SelfTraining(),
    rule: TemporalRule = TemporalRule(),
    log: Callable[[str], None] | None = None,
    final: bool = True,
    **train_options: Any,
) -> SelfTrained:
    """Train on takes that may hold glitches: held-out fold models and the model of them all.

    Parameters
    ----------
    motions : sequence of Motion
        The takes of one skeleton (joint order may differ; see :func:`skeleton_key`).
    settings : SelfTraining
        Folds and rounds.
    rule : TemporalRule
        The temporal rule that finds the glitches (and cleans with the fold models).
    log : callable(str), optional
        Receives one line per round.
    final : bool
        Also train the model of every take (``models``); False leaves it None (an evaluation
        that grades the held-out cleaning only).
    **train_options
        Passed to every :meth:`ModelSet.train` (``method``, ``seed``, ``max_patterns``, map
        parameters, ``n_jobs``, ...).

    Returns
    -------
    SelfTrained

    Raises
    ------
    MocapError
        For no takes, or skeletons that differ (:class:`SkeletonMismatchError`).
    """
    t0 = time.perf_counter()
    motions = list(motions)
    if not motions:
        raise MocapError("no takes to train on")
    say = log or (lambda line: None)
    stretches = fold_stretches(motions, settings)
    n_folds = 1 + max(f for st in stretches for f, _, _ in st)
    excluded = [temporal_glitches(m, rule, settings.leave_out) & m.valid for m in motions]
    cells = sum(int(m.valid.sum()) for m in motions)
    left_out = [sum(int(e.sum()) for e in excluded)]
    folds: list[ModelSet] = []
    rounds = 0
    while True:
        rounds += 1
        folds = [
            ModelSet.train(fold_training_takes(motions, excluded, stretches, f), **train_options)
            for f in range(n_folds)
        ]
        corrected = []
        for i, m in enumerate(motions):
            res = clean_stretches(
                m, [(folds[f], a, b) for f, a, b in stretches[i]], rule=rule, coverage=False
            )
            corrected.append(_corrected_cells(res, m))
        new = [(c & ~e) for c, e in zip(corrected, excluded, strict=True)]
        gain = sum(int(n.sum()) for n in new)
        say(
            f"round {rounds}: {n_folds} fold models trained without {left_out[-1]} cells marked "
            f"as glitches; they corrected {gain} more"
        )
        if rounds >= settings.max_rounds or gain <= settings.min_gain * cells:
            break
        excluded = [e | n for e, n in zip(excluded, new, strict=True)]
        left_out.append(sum(int(e.sum()) for e in excluded))
    # The model to reuse leaves out what the last held-out models corrected too.
    final_excluded = [e | c for e, c in zip(excluded, corrected, strict=True)]
    models = None
    if final:
        kept = [_without(m, e) for m, e in zip(motions, final_excluded, strict=True)]
        models = ModelSet.train(kept, **train_options)
    return SelfTrained(
        models=models,
        folds=folds,
        stretches=stretches,
        excluded=final_excluded,
        rounds=rounds,
        left_out=left_out,
        seconds=time.perf_counter() - t0,
        names=[m.name for m in motions],
    )


# ------------------------------------------------------------------------------- files
def training_key(
    paths: Sequence[Path],
    settings: SelfTraining,
    train_options: Mapping[str, Any],
    read_options: Mapping[str, Mapping[str, Any]],
    rule: TemporalRule = TemporalRule(),
) -> str:
    """What self-trained models depend on, as a hash: the takes' contents in their order, the
    self-training settings, the training and reader options, the temporal rule and the tool's
    version. Models saved with the same key are what training again would give."""
    record = {
        "takes": [file_sha256(p) for p in paths],
        "settings": dataclasses.asdict(settings),
        "train": dict(train_options),
        "read": {k: dict(v) for k, v in sorted(read_options.items())},
        "rule": dataclasses.asdict(rule),
        "version": __version__,
    }
    text = json.dumps(record, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _reusable(folder: Path, key: str) -> tuple[dict[str, Any], list[tuple[str, str]]] | None:
    """The self-training record and (folder, hash) of each fold model saved in ``folder`` by a
    training with ``key``; None when anything is missing, unreadable or of another training."""
    try:
        record = ModelSet.load(folder).manifest.get("self_training") or {}
        if record.get("key") != key:
            return None
        n = int(record["folds"])
        folds = []
        for k in range(1, n + 1):
            fm = ModelSet.load(folder / "folds" / f"fold_{k}")
            if fm.manifest.get("self_training") != {"fold": k, "of": n, "key": key}:
                return None
            folds.append((str(folder / "folds" / f"fold_{k}"), fm.config_hash()))
    except (MocapError, OSError, KeyError, TypeError, ValueError):
        return None
    return record, folds


@dataclass
class SelfCleanResult:
    """What :func:`self_clean` did.

    Attributes
    ----------
    batch : BatchResult or None
        The cleaning (its manifest says which model cleaned each file); None for a dry run.
    models : dict of str to Path
        Model folder per skeleton (``OUT/model``, or ``OUT/model/skeleton_N`` for several).
    trained : dict of str to dict
        Per model folder: takes, folds, rounds, cells left out, seconds.
    planned_files : list of str
        A dry run: the files that would be trained on and cleaned.
    """

    batch: BatchResult | None
    models: dict[str, Path] = field(default_factory=dict)
    trained: dict[str, dict[str, Any]] = field(default_factory=dict)
    planned_files: list[str] = field(default_factory=list)


def self_clean(
    inputs: Iterable[str | os.PathLike[str]],
    out_dir: str | os.PathLike[str],
    *,
    settings: SelfTraining = SelfTraining(),
    train_options: Mapping[str, Any] | None = None,
    read_options: Mapping[str, Mapping[str, Any]] | None = None,
    recursive: bool = True,
    dry_run: bool = False,
    log: Callable[[str], None] | None = None,
    **batch_options: Any,
) -> SelfCleanResult:
    """Clean files with no model given: train on them (:func:`self_train`) and clean them.

    The takes are grouped by skeleton (:func:`skeleton_key`); each group trains its own models,
    saved in ``out_dir/model`` (one skeleton) or ``out_dir/model/skeleton_N`` (several, in the
    order their first file is found), with the held-out fold models in its ``folds/`` folder.
    Every file is then cleaned by the fold models that did not see it.

    Parameters
    ----------
    inputs : iterable of path
        Files and folders.
    out_dir : path
        As for :func:`mocap_clean.batch.clean_batch`; also receives the model folders.
    settings : SelfTraining
    train_options : mapping, optional
        :meth:`ModelSet.train` options (``method``, ``seed``, ``max_patterns``, map parameters).
    read_options : mapping, optional
        Reader options per suffix.
    dry_run : bool
        Train nothing, clean nothing, write nothing: the files are read and grouped only.
    log : callable(str), optional
        Receives a line per skeleton and round.
    **batch_options
        Passed to :func:`clean_batch` (``workers``, ``overwrite``, ``force``, ``novel``, ...).

    Raises
    ------
    MocapError
        Before any cleaning, when no file can be read (a file that cannot be read is otherwise
        left to the batch, which records it as failed).
    """
    say = log or (lambda line: None)
    out = Path(out_dir)
    model_root = out / "model"
    options = normalise_read_options(read_options)
    files = discover_inputs(inputs, recursive=recursive, exclude=[out])
    groups: dict[Any, list[tuple[Path, Motion]]] = {}
    for f in files:
        try:
            m = read_motion(f.path, **options.get(f.path.suffix.lower(), {}))
        except MocapError:
            continue  # the batch reads it again and records why it fails
        groups.setdefault(skeleton_key(m), []).append((f.path, m))
    if not groups:
        raise MocapError("no readable motion file to train on", file=out)
    opts = dict(train_options or {})
    plan = []
    for g, (_, members) in enumerate(groups.items(), 1):
        folder = model_root if len(groups) == 1 else model_root / f"skeleton_{g}"
        key = training_key([p for p, _ in members], settings, opts, options)
        plan.append((folder, members, key, None if dry_run else _reusable(folder, key)))
    for folder, _, _, reuse in plan:
        if not dry_run and reuse is None and (folder / MANIFEST_NAME).is_file():
            say(f"{folder}: trained on other takes or settings; it will be trained again")
    if not dry_run and any(reuse is None for *_, reuse in plan):
        # New models make every earlier output another configuration: refuse before training.
        check_blocked(files, out, bool(batch_options.get("overwrite", False)))
    result_models: dict[str, Path] = {}
    trained: dict[str, dict[str, Any]] = {}
    pieces: dict[str, tuple[tuple[str, str, int, int], ...]] = {}
    training_label: dict[str, str] = {}
    for folder, members, key, reuse in plan:
        label = str(folder.relative_to(out))
        result_models[label] = folder
        takes = f"{len(members)} take{'s' if len(members) != 1 else ''}"
        if dry_run:
            say(f"{folder}: self-training on {takes} of one skeleton")
            continue
        t0 = time.perf_counter()
        motions = [m for _, m in members]
        if reuse is not None:
            record, fold_dirs = reuse
            say(
                f"{folder}: reusing the models trained on the same {takes} with the same "
                "settings (nothing trained)"
            )
            rounds, left = int(record["rounds"]), int(record["left_out_cells"][-1])
            stretches = fold_stretches(motions, settings)
        else:
            say(f"{folder}: self-training on {takes} of one skeleton")
            st = self_train(motions, settings=settings, log=say, **opts)
            assert st.models is not None
            folder.parent.mkdir(parents=True, exist_ok=True)
            st.models.manifest["self_training"] = {
                **st.record(settings),
                "inputs": [{"file": p.name, "sha256": file_sha256(p)} for p, _ in members],
                "key": key,
            }
            st.models.save(folder, overwrite=True)
            fold_dirs = []
            (folder / "folds").mkdir(exist_ok=True)
            for k, fm in enumerate(st.folds, 1):
                # The key too: a fold of an earlier training is never taken for this one's.
                fm.manifest["self_training"] = {"fold": k, "of": len(st.folds), "key": key}
                fold_dirs.append((str(fm.save(folder / "folds" / f"fold_{k}", overwrite=True)),
                                  fm.config_hash()))  # fmt: skip
            rounds, left, stretches = st.rounds, st.left_out[-1], st.stretches
        for (path, _), stretch in zip(members, stretches, strict=True):
            akey = str(path.absolute())
            pieces[akey] = tuple((*fold_dirs[f], a, b) for f, a, b in stretch)
            folds_used = sorted({f + 1 for f, _, _ in stretch})
            training_label[akey] = (
                f"self-trained ({label}, fold {', '.join(map(str, folds_used))} of "
                f"{len(fold_dirs)}, {rounds} round{'s' if rounds != 1 else ''})"
            )
        trained[label] = {
            "takes": len(members),
            "folds": len(fold_dirs),
            "rounds": rounds,
            "left_out_cells": left,
            "seconds": round(time.perf_counter() - t0, 3),
            "reused": reuse is not None,
        }
    if dry_run:
        return SelfCleanResult(None, result_models, trained, [f.label for f in files])
    first_model = next(iter(result_models.values()))
    batch = clean_batch(
        inputs, first_model, out, read_options=read_options, recursive=recursive,
        pieces=pieces, training=training_label, **batch_options,
    )  # fmt: skip
    return SelfCleanResult(batch, result_models, trained)
