"""What every reader shares: quaternion cells normalised, the frame time, the Motion assembled."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from rigidmap import quaternion as Q

from ...errors import ParseError
from ...motion import Motion
from .grids import _FrameGrid, _TextGrid

#: A quaternion shorter than this is malformed (not a gap).
_ZERO_NORM = 1e-9
#: Quaternions whose norm is within this of 1 are not rescaled (a few float64 ulps).
_UNIT_TOL = 8 * np.finfo(np.float64).eps


def _frame_time(times: NDArray[np.float64] | None, frame_rate: float | None) -> float:
    """Seconds per frame: the median step of ``times``, else ``1 / frame_rate``, else NaN."""
    if times is not None:
        d = np.diff(times)
        d = d[np.isfinite(d)]
        if d.size:
            return float(np.median(d))
    return 1.0 / float(frame_rate) if frame_rate else float("nan")


def _quaternion_cells(
    grid: _TextGrid | _FrameGrid,
    comps: NDArray[np.float64],
    row_of_cell: NDArray[np.int64],
    frame_numbers: NDArray[np.int64],
    cell_frame: NDArray[np.int64],
    cell_joint: NDArray[np.int64],
    names: list[str],
) -> NDArray[np.float64]:
    """Normalise quaternion rows ``(n, 4)``; NaN rows stay NaN; zero norm is a ParseError."""
    gap = ~np.isfinite(comps).all(axis=1)
    norm = np.linalg.norm(np.where(gap[:, None], 0.0, comps), axis=1)
    zero = ~gap & (norm < _ZERO_NORM)
    if zero.any():
        k = int(np.flatnonzero(zero)[0])
        where = grid.where(int(row_of_cell[k]))
        raise ParseError(
            ("" if where else f"row {int(row_of_cell[k])}: ") + "zero-norm quaternion",
            file=grid.path,
            frame=int(frame_numbers[cell_frame[k]]),
            joint=names[int(cell_joint[k])],
            **where,
        )
    out = np.full_like(comps, np.nan)
    ok = ~gap
    # Unit to rounding already: keep the bits, so write → read round trips are exact.
    scale = np.where(np.abs(norm - 1.0) <= _UNIT_TOL, 1.0, norm)
    out[ok] = comps[ok] / scale[ok, None]
    return out


def _finish(
    names, parents, quats, frame_time, orders, values, rotation_columns, path, raw, channels=None
) -> Motion:
    valid = np.isfinite(quats).all(axis=-1)
    quats = Q.make_continuous(quats, axis=0)
    return Motion(
        joint_names=names,
        parents=parents,
        quaternions=quats,
        frame_time=frame_time,
        channels=channels,
        rotation_orders=orders,
        valid=valid,
        values=values,
        rotation_columns=rotation_columns,
        path=path,
        format=raw.pop("format", "table"),
        raw=raw,
    )
