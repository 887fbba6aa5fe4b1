"""The `Motion` data model: a skeleton, per-frame joint rotations as quaternions, and the raw data as read.

Every reader returns a :class:`Motion`; every writer starts from ``motion.raw``/``motion.values`` (the
data exactly as read) and replaces only the cells whose rotation was changed
(``motion.changed``). Rotations are quaternions ``(frames, joints, 4)``, scalar first, float64,
sign-continuous along time per joint. ``motion.valid`` is ``False`` where data is missing (gaps);
missing cells hold NaN quaternions and are never trained on, tested or filled.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rigidmap import quaternion as Q

from .errors import ConfigError, MocapError, SkeletonMismatchError

__all__ = ["FrameRange", "Motion", "mirror_pairs"]


@dataclass(eq=False)
class Motion:
    """One take: skeleton, rotations, validity, and what is needed to write it back unchanged.

    Attributes
    ----------
    joint_names : list of str, length J
    parents : ndarray of int, shape (J,)
        Index of each joint's parent, ``-1`` for a root. Parents come before children.
    offsets : ndarray, shape (J, 3)
        Joint offsets from the parent (file units); zeros where the format has none.
    channels : list of tuple of str, length J
        Each joint's channels as the file lists them (BVH names such as ``"Zrotation"``); empty
        where the format has no channel list.
    rotation_orders : list of (str or None), length J
        Intrinsic Euler order of the joint's rotation values (``"ZXY"``), or ``None`` when the
        rotation is stored another way (quaternion, matrix) or the joint has no rotation.
    end_sites : dict of int to ndarray (3,)
        End Site offsets keyed by the joint that carries them.
    frame_time : float
        Seconds per frame.
    quaternions : ndarray, shape (F, J, 4)
        Joint rotations relative to the parent, scalar first; NaN where ``valid`` is False.
    valid : ndarray of bool, shape (F, J)
    values : ndarray, shape (F, C) or None
        The raw numeric channel table as read (degrees for Euler angles), when the format has one.
    rotation_columns : ndarray of int, shape (J, 3)
        For each Euler joint, the columns of ``values`` holding its three angles in ``order``
        sequence; ``-1`` for joints without Euler values.
    changed : ndarray of bool, shape (F, J)
        Cells whose rotation was replaced since reading.
    path : Path or None
        The file this was read from.
    format : str
        ``"bvh"``, ``"c3d"``, ``"table"``, ... — selects the writer.
    raw : dict
        Format-specific data the writer needs to reproduce the file (header text, value tokens, ...).
    """

    joint_names: list[str]
    parents: NDArray[np.int64]
    quaternions: NDArray[np.float64]
    frame_time: float
    offsets: NDArray[np.float64] | None = None
    channels: list[tuple[str, ...]] | None = None
    rotation_orders: list[str | None] | None = None
    end_sites: dict[int, NDArray[np.float64]] = field(default_factory=dict)
    valid: NDArray[np.bool_] | None = None
    values: NDArray[np.float64] | None = None
    rotation_columns: NDArray[np.int64] | None = None
    changed: NDArray[np.bool_] | None = None
    path: Path | None = None
    format: str = "unknown"
    raw: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.joint_names = [str(n) for n in self.joint_names]
        j = len(self.joint_names)
        self.parents = np.asarray(self.parents, dtype=np.int64).reshape(-1)
        if self.parents.shape != (j,):
            raise ValueError(f"Expected `parents` to have shape ({j},), got {self.parents.shape}.")
        q = np.asarray(self.quaternions, dtype=np.float64)
        if q.ndim != 3 or q.shape[1:] != (j, 4):
            raise ValueError(
                f"Expected `quaternions` to have shape (frames, {j}, 4), got {q.shape}."
            )
        self.quaternions = q
        f = q.shape[0]
        if self.valid is None:
            self.valid = np.isfinite(q).all(axis=-1)
        self.valid = np.asarray(self.valid, dtype=bool)
        if self.valid.shape != (f, j):
            raise ValueError(f"Expected `valid` to have shape ({f}, {j}), got {self.valid.shape}.")
        if self.offsets is None:
            self.offsets = np.zeros((j, 3))
        self.offsets = np.asarray(self.offsets, dtype=np.float64)
        if self.channels is None:
            self.channels = [() for _ in range(j)]
        if self.rotation_orders is None:
            self.rotation_orders = [None] * j
        if self.rotation_columns is None:
            self.rotation_columns = np.full((j, 3), -1, dtype=np.int64)
        self.rotation_columns = np.asarray(self.rotation_columns, dtype=np.int64)
        if self.changed is None:
            self.changed = np.zeros((f, j), dtype=bool)
        self.frame_time = float(self.frame_time)
        if self.path is not None:
            self.path = Path(self.path)

    # ------------------------------------------------------------------ shape
    @property
    def n_frames(self) -> int:
        return int(self.quaternions.shape[0])

    @property
    def n_joints(self) -> int:
        return len(self.joint_names)

    @property
    def frame_rate(self) -> float:
        return 1.0 / self.frame_time if self.frame_time > 0 else float("nan")

    @property
    def signature(self) -> tuple[tuple[str, ...], tuple[int, ...]]:
        """The skeleton's identity: joint names and parent indices."""
        return tuple(self.joint_names), tuple(int(p) for p in self.parents)

    @property
    def name(self) -> str:
        return str(self.path) if self.path is not None else "<motion>"

    def joint_index(self, joint: str | int) -> int:
        """Index of a joint given by name or index; a clear error names the file and the joint."""
        if isinstance(joint, (int, np.integer)):
            if not 0 <= int(joint) < self.n_joints:
                raise MocapError(
                    f"joint index {joint} out of range (0..{self.n_joints - 1})", file=self.path
                )
            return int(joint)
        try:
            return self.joint_names.index(joint)
        except ValueError:
            raise MocapError(
                f"no joint named {joint!r}; the skeleton has {self.n_joints} joints "
                f"({', '.join(self.joint_names[:8])}{', ...' if self.n_joints > 8 else ''})",
                file=self.path,
            ) from None

    def check_skeleton(self, names: Sequence[str], parents: Sequence[int] | None = None) -> None:
        """Raise :class:`SkeletonMismatchError` listing the joints that differ from ``names``."""
        mine = list(self.joint_names)
        theirs = list(names)
        missing = [n for n in theirs if n not in mine]
        extra = [n for n in mine if n not in theirs]
        moved: list[str] = []
        if not missing and not extra and parents is not None:
            pmap = {
                n: (theirs[p] if p >= 0 else None) for n, p in zip(theirs, parents, strict=True)
            }
            for i, n in enumerate(mine):
                mp = mine[self.parents[i]] if self.parents[i] >= 0 else None
                if pmap[n] != mp:
                    moved.append(f"{n} (parent {mp!r}, expected {pmap[n]!r})")
        if missing or extra or moved:
            parts = []
            if missing:
                parts.append("missing " + ", ".join(missing))
            if extra:
                parts.append("not in the model " + ", ".join(extra))
            if moved:
                parts.append("different parents " + ", ".join(moved))
            raise SkeletonMismatchError(
                "skeleton does not match: " + "; ".join(parts), file=self.path
            )

    # -------------------------------------------------------------- selection
    def select_frames(self, frames: ArrayLike | slice) -> Motion:
        """A new Motion holding the chosen frames (raw data is sliced alike; the writer still works)."""
        idx = np.arange(self.n_frames)[frames] if isinstance(frames, slice) else np.asarray(frames)
        if idx.dtype == bool:
            idx = np.flatnonzero(idx)
        raw = dict(self.raw)
        if "tokens" in raw:
            raw["tokens"] = raw["tokens"][idx]
        if "frame_index" in raw:
            raw["frame_index"] = np.asarray(raw["frame_index"])[idx]
        else:
            raw["frame_index"] = idx
        return dataclasses.replace(
            self,
            quaternions=self.quaternions[idx].copy(),
            valid=self.valid[idx].copy(),
            values=None if self.values is None else self.values[idx].copy(),
            changed=self.changed[idx].copy(),
            raw=raw,
        )

    def select_joints(self, joints: Sequence[str | int]) -> Motion:
        """A new Motion restricted to some joints, for analysis (it cannot be written back).

        A joint whose parent is not selected takes its nearest selected ancestor as parent.
        """
        idx = [self.joint_index(j) for j in joints]
        pos = {old: new for new, old in enumerate(idx)}
        parents = []
        for old in idx:
            p = int(self.parents[old])
            while p >= 0 and p not in pos:
                p = int(self.parents[p])
            parents.append(pos[p] if p >= 0 else -1)
        return Motion(
            joint_names=[self.joint_names[i] for i in idx],
            parents=np.asarray(parents),
            quaternions=self.quaternions[:, idx].copy(),
            frame_time=self.frame_time,
            offsets=self.offsets[idx].copy(),
            channels=[self.channels[i] for i in idx],
            rotation_orders=[self.rotation_orders[i] for i in idx],
            end_sites={pos[k]: v for k, v in self.end_sites.items() if k in pos},
            valid=self.valid[:, idx].copy(),
            values=None,
            rotation_columns=None,
            changed=self.changed[:, idx].copy(),
            path=self.path,
            format="subset",
            raw={},
        )

    # ------------------------------------------------------------ replacement
    def replace_rotations(
        self, frames: ArrayLike, joints: ArrayLike, quaternions: ArrayLike
    ) -> Motion:
        """A new Motion with the rotations of the given (frame, joint) cells replaced.

        Parameters
        ----------
        frames, joints : array_like of int, shape (n,)
            The cells to change (joint indices).
        quaternions : array_like, shape (n, 4)
            Their new rotations (normalised here). Euler joints get new angle values chosen nearest
            the cell's original angles, so unwrapped tracks keep no ±180° jumps.
        """
        frames = np.asarray(frames, dtype=np.int64).reshape(-1)
        joints = np.asarray(joints, dtype=np.int64).reshape(-1)
        new_q = Q.normalize(np.asarray(quaternions, dtype=np.float64).reshape(-1, 4))
        if not (frames.shape == joints.shape == new_q.shape[:1]):
            raise ValueError(
                f"Expected `frames`, `joints` and `quaternions` of one length, got "
                f"{frames.shape[0]}, {joints.shape[0]} and {new_q.shape[0]}."
            )
        if frames.size and (frames.min() < 0 or frames.max() >= self.n_frames):
            raise ValueError(f"frame index out of range 0..{self.n_frames - 1}")
        if joints.size and (joints.min() < 0 or joints.max() >= self.n_joints):
            raise ValueError(f"joint index out of range 0..{self.n_joints - 1}")
        quats = self.quaternions.copy()
        # Keep the track sign-continuous: take the sign nearest the value being replaced.
        old = quats[frames, joints]
        s = np.where(np.nansum(old * new_q, axis=-1) < 0.0, -1.0, 1.0)
        quats[frames, joints] = new_q * s[:, None]
        changed = self.changed.copy()
        changed[frames, joints] = True
        values = None if self.values is None else self.values.copy()
        if values is not None:
            for j in np.unique(joints):
                order = self.rotation_orders[j]
                cols = self.rotation_columns[j]
                if order is None or (cols < 0).any():
                    continue
                sel = joints == j
                fr = frames[sel]
                ref = values[fr][:, cols]
                ref = np.where(np.isfinite(ref), ref, 0.0)
                values[np.ix_(fr, cols)] = Q.euler_nearest(new_q[sel], order, ref, degrees=True)
        return dataclasses.replace(self, quaternions=quats, changed=changed, values=values)

    def summary(self) -> dict[str, Any]:
        """A short description for ``mocap-clean inspect``."""
        return {
            "file": self.name,
            "format": self.format,
            "frames": self.n_frames,
            "joints": self.n_joints,
            "frame_rate": round(self.frame_rate, 6),
            "duration_s": round(self.n_frames * self.frame_time, 6),
            "gaps": int((~self.valid).sum()),
            "joint_names": list(self.joint_names),
            "rotation_orders": list(self.rotation_orders),
        }


@dataclass(frozen=True)
class FrameRange:
    """A range of a take's frames, half-open like a Python slice: ``start`` ≤ frame < ``stop``.

    In ``"frames"``, the numbers are the file's frame numbers counted from 0 (the ``frame`` column
    of the reports); in ``"seconds"``, times from the first frame (frame ``i`` is at
    ``i * frame_time``), and the range holds the frames whose time lies in ``[start, stop)``.
    ``None`` is the take's start or end; a ``stop`` past the end means the end.

    ``FrameRange.parse("100:900")`` is frames 100 to 899; ``FrameRange.parse("2.5:10", "seconds")``
    the frames from 2.5 s up to, not including, 10 s.
    """

    start: float | None = None
    stop: float | None = None
    unit: str = "frames"

    def __post_init__(self) -> None:
        if self.unit not in ("frames", "seconds"):
            raise ConfigError(f"a frame range is in frames or seconds, got {self.unit!r}")
        for end in (self.start, self.stop):
            if end is not None and (not np.isfinite(end) or end < 0):
                raise ConfigError(f"a frame range needs ends of 0 or more, got {self.text()!r}")
            if end is not None and self.unit == "frames" and end != int(end):
                raise ConfigError(f"frame numbers are whole numbers, got {end:g}")
        if self.start is not None and self.stop is not None and self.stop <= self.start:
            raise ConfigError(f"empty range {self.text()!r}: its end must come after its start")

    @classmethod
    def parse(cls, text: str, unit: str = "frames") -> FrameRange:
        """``"START:STOP"`` (either end may be left out: ``"100:"``, ``":900"``)."""
        first, sep, second = str(text).partition(":")
        option = "--frames" if unit == "frames" else "--time"
        if not sep or ":" in second:
            raise ConfigError(f"{option} expects START:STOP (e.g. 100:900 or 100:), got {text!r}")
        try:
            ends = [None if not v.strip() else float(v) for v in (first, second)]
        except ValueError:
            raise ConfigError(f"{option} expects numbers START:STOP, got {text!r}") from None
        return cls(ends[0], ends[1], unit)

    def text(self) -> str:
        """The range as written on the command line (``"100:900"``, ``"2.5:10 s"``)."""

        def end(v: float | None) -> str:
            return "" if v is None else (f"{int(v)}" if self.unit == "frames" else f"{v:g}")

        return f"{end(self.start)}:{end(self.stop)}" + (" s" if self.unit == "seconds" else "")

    def indices(self, motion: Motion) -> slice:
        """The range as a slice of ``motion``'s frames.

        Raises
        ------
        MocapError
            When the range holds no frame of ``motion`` (it starts past the end), or it is in
            seconds and the take has no frame rate.
        """
        n = motion.n_frames
        if self.unit == "frames":
            lo = 0 if self.start is None else int(self.start)
            hi = n if self.stop is None else min(int(self.stop), n)
        else:
            dt = float(motion.frame_time)
            if not (np.isfinite(dt) and dt > 0):
                raise MocapError(
                    f"--time {self.text()}: the take has no frame rate; use --frames",
                    file=motion.path,
                )
            # A frame whose time equals an end within rounding counts as at that end.
            eps = 1e-9
            lo = 0 if self.start is None else int(np.ceil(self.start / dt - eps))
            hi = n if self.stop is None else min(int(np.ceil(self.stop / dt - eps)), n)
        if lo >= hi:
            length = f"{n} frames" + (
                "" if self.unit == "frames" else f", {n * float(motion.frame_time):g} s"
            )
            raise MocapError(
                f"range {self.text()} holds no frame of this take ({length})", file=motion.path
            )
        return slice(lo, hi)

    def record(self) -> str:
        """The range for manifests and configuration hashes."""
        return self.text()


_LR = {"l": "r", "r": "l", "L": "R", "R": "L"}


def _mirror_names(name: str) -> list[tuple[str, bool]]:
    """Candidate mirror names of ``name``, each with whether ``name`` is the left one."""
    out: list[tuple[str, bool]] = []
    # "left"/"right" anywhere, any case (LeftUpLeg, hip_left, RIGHT_ARM), case kept.
    found = re.findall(r"(?i)left|right", name)
    if found:

        def swap(m: re.Match[str]) -> str:
            word = "right" if m.group(0).lower() == "left" else "left"
            if m.group(0).isupper():
                return word.upper()
            return word.capitalize() if m.group(0)[0].isupper() else word

        out.append((re.sub(r"(?i)left|right", swap, name), found[0].lower() == "left"))
    # Prefixes: l_/r_ (l_thigh), L_/R_, L/R or l/r before an upper-case letter (LKneeAngles, lHip).
    m = re.fullmatch(r"([lrLR])(_.+|[A-Z].*)", name)
    if m:
        out.append((_LR[m.group(1)] + m.group(2), m.group(1) in "lL"))
    # Suffixes: _l/_r, _L/_R (hip_flexion_r, thigh_L).
    m = re.fullmatch(r"(.+_)([lrLR])", name)
    if m:
        out.append((m.group(1) + _LR[m.group(2)], m.group(2) in "lL"))
    return out


def mirror_pairs(joint_names: Sequence[str]) -> list[tuple[int, int]]:
    """Left/right mirror joints, found by name.

    Recognised: ``Left…``/``Right…`` and ``left``/``right`` anywhere in any case (CMU
    ``LeftUpLeg``/``RightUpLeg``, ``hip_left``), ``l_``/``r_`` and ``L_``/``R_`` prefixes (Theia
    ``l_thigh``), an ``L``/``R`` (or ``l``/``r``) prefix before an upper-case letter (Plug-in-Gait
    ``LKneeAngles``, CMU ``LThumb``, GAMES-105 ``lHip``), ``_l``/``_r`` and ``_L``/``_R``
    suffixes (OpenSim ``hip_r``, ``hip_flexion_r``).

    Parameters
    ----------
    joint_names : sequence of str, length J

    Returns
    -------
    list of (int, int)
        ``(left, right)`` joint indices, each joint in at most one pair, sorted by the left index.
    """
    names = [str(n) for n in joint_names]
    index = {n: i for i, n in enumerate(names)}
    pairs: list[tuple[int, int]] = []
    used: set[int] = set()
    for i, name in enumerate(names):
        if i in used:
            continue
        for other, is_left in _mirror_names(name):
            j = index.get(other)
            if j is None or j == i or j in used:
                continue
            pairs.append((i, j) if is_left else (j, i))
            used.update((i, j))
            break
    return sorted(pairs)
