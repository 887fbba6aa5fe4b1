"""Tables in and out: long/wide CSV and parquet, Xsens DOT exports, OpenSim ``.mot`` coordinates.

Table rules
-----------
Long form
    One row per (frame, joint): columns ``frame`` (integer) and ``joint`` (name), then either a
    quaternion ``w, x, y, z`` (scalar first) or three Euler angles ``rx, ry, rz`` in degrees.
    **``rx, ry, rz`` are always the angles about the X, Y and Z axes**, whatever the order; the
    order (intrinsic, upper case, e.g. ``"ZXY"``: rotate about Z, then the new X, then the new Y)
    comes from an ``order`` column (one value per joint) or the ``order=`` argument (a string
    for every joint or a dict ``{joint: order}``); the column wins when both are given.
    Optional columns: ``time`` (seconds, gives the frame time) and ``parent`` (the joint's
    parent name, empty for a root). Frames run from the smallest to the largest frame number;
    a (frame, joint) without a row, or with a NaN/empty value, is a gap (``valid`` False).
Wide form
    One row per frame: optional ``frame`` and ``time``, then per joint ``<joint>_w, <joint>_x,
    <joint>_y, <joint>_z`` or ``<joint>_rx, <joint>_ry, <joint>_rz``. Joint names may contain
    underscores: the suffix is taken from the right. Other columns are kept and written back.
    Parents come from ``parents=`` (a dict ``{joint: parent}`` or a list of indices); without it
    every joint is a root (``-1``). Row ``i`` is frame ``i``.
Xsens DOT export
    ``key:,value`` header lines, then a column row starting ``PacketCounter``/``SampleTimeFine``;
    ``Quat_W, Quat_X, Quat_Y, Quat_Z`` give one joint, named by ``joint=`` or from the file name
    (``xsens_dot_pelvis_quat.csv`` → ``"pelvis"``: the stem's ``_``/``-`` parts without
    ``xsens``, ``dot``, ``quat``, ``quaternion``, ``export``). Frame time from ``SampleTimeFine``
    (µs), else the ``OutputRate`` header, else ``frame_rate=``, else 60 Hz. All other columns
    (``FreeAcc_*``, ``Status``, ...) stay in ``motion.raw`` and are written back as read.

Quaternions are normalised (those already unit to within a few ulps keep their bits, so a
write → read round trip is exact) and made sign-continuous along time. A NaN (``nan``/``NaN``) or
empty component makes the cell a gap; a zero-norm quaternion or an infinite value is malformed
input and raises :class:`~mocap_clean.ParseError` naming the file, the line (CSV; the row for
parquet), the frame and the joint; any other non-number in a column the reader interprets (frame,
time, rotations; Xsens ``PacketCounter``/``SampleTimeFine``) raises a ParseError naming the line
and the column. Other columns are carried as text. CSV cells are split on the delimiter (``,``;
a leading Excel ``sep=`` line sets another); quotes are not interpreted, so a quoted cell holding
the delimiter is not supported.

Writing back (:func:`write_table` on a motion read from a table, same suffix and form): every line
is reproduced from the text as read, and only the rotation cells of changed (frame, joint) cells
are replaced — quaternions with the sign nearest the file's original value, Euler angles with
the triple nearest the original angles. Changed values are written with ``repr`` (float64 round
trip) or ``precision`` decimals. Parquet values are float64, so they round-trip exactly anyway.

OpenSim ``.mot``
----------------
Header lines up to ``endheader`` are kept verbatim; ``inDegrees=no`` means radians. Coordinates
map to joints through :data:`MOT_JOINTS`, a table of OpenSim's gait models (gait2392 / gait2354 /
Hamner 2010 full body). An OpenSim ``CustomJoint`` applies its rotation axes as a
body-fixed (intrinsic) sequence ``rotation1, rotation2, rotation3``, so a joint's rotation is
``exp(a1·q1) · exp(a2·q2) · exp(a3·q3)``. Checked against ``Gait2392_Simbody/subject01.osim``
(opensim-models): ``ground_pelvis`` = tilt about Z, list about X, rotation about Y; ``hip_r`` =
flexion Z, adduction X, rotation Y (intrinsic ``"ZXY"``); ``knee_r`` = Z. The ankle and subtalar
axes are the model's oblique axes (``ankle_angle_r`` about (−0.10501355, −0.17402245, 0.97912632),
``subtalar_angle_r`` about (0.78717961, 0.60474746, −0.12094949), the gait2392 values as quoted
in public analysis scripts of that model, not read from the ``.osim`` here);
the left side mirrors the right through the sagittal (XY) plane, so an axis (x, y, z) becomes
(−x, −y, z): ``hip_l`` adduction about −X and rotation about −Y (the mirror rule is how the
models are built; the left-side axes were not read from the ``.osim`` here). The mtp axis
(−0.5809544, 0, 0.81393611) and the shoulder (``arm_flex/add/rot``, Z/X/Y like the hip) follow the
same models but were not re-checked against the ``.osim`` files here. Elbow, forearm and wrist
coordinates (``elbow_flex``, ``pro_sup``, ``wrist_*``) are model-specific oblique axes and are not
mapped; like translations (``pelvis_tx``) and every coordinate missing from the table, they are
carried in ``motion.raw`` and written back untouched. A joint is built only when all of its
coordinates are present. Pass ``joints=`` to :func:`read_mot` for another model.

:func:`write_mot` writes the header verbatim and every cell as read, except the coordinates of
changed joints: a 3-coordinate joint gets the Euler triple nearest the original angles; **a
1-coordinate joint gets the twist of the corrected rotation about its axis** (the corrected
rotation is projected onto the joint's axis: the nearest rotation that joint can take; any
off-axis part of the correction is dropped), unwrapped to the turn nearest the original angle.
New cells are right-aligned to the original cell width. ``valid`` is False for a joint in a frame
where any of its coordinates is not finite. Every column of a ``.mot`` must be numeric.

Modules
-------
``read`` long/wide tables and :func:`read_table`; ``xsens`` Xsens DOT exports; ``mot`` the
``.mot`` files; ``opensim`` :data:`MOT_JOINTS` and the coordinate axis chain; ``write``
:func:`write_table`; ``grids`` the text/parquet grids as read; ``assemble`` what the readers share.
"""

from __future__ import annotations

from .mot import read_mot, write_mot
from .opensim import MOT_JOINTS
from .read import EULER_COLUMNS, QUAT_COLUMNS, read_table
from .write import write_table

# public, though never listed in __all__
from .xsens import XSENS_QUAT_COLUMNS as XSENS_QUAT_COLUMNS

__all__ = [
    "EULER_COLUMNS",
    "MOT_JOINTS",
    "QUAT_COLUMNS",
    "read_mot",
    "read_table",
    "write_mot",
    "write_table",
]
