"""C3D files through ezc3d: segment poses (ROTATION group) and Euler joint angles (POINT data).

Two kinds of C3D carry joint rotations:

``"rotations"`` — a ROTATION group (Theia3D, Visual3D)
    A 4×4 global pose per segment per frame (``ROTATION:LABELS``, e.g. ``pelvis_4X4``), and a
    residual word. A pose holding NaN, or with residual −1, is a gap (how Theia3D and Visual3D
    mark a frame they could not solve): ``valid`` is False and the quaternion NaN, never filled.
    Any other pose must be a rotation (orthonormal within ``POSE_TOLERANCE``, determinant > 0,
    no Inf); one that is not comes from a damaged file (a flipped, dropped or repeated word) and
    is refused, naming the segment and frame, unless ``bad_poses="gap"`` reads it as a gap with
    a :class:`~mocap_clean.MocapWarning` (its bytes are still written back as read). Joint rotations
    are ``parent⁻¹ · child`` over a segment tree (:mod:`mocap_clean.io.trees`; the Theia3D default
    tree is used when no tree is given); a root's joint rotation is its global orientation. A joint
    is valid where its segment and its parent segment both are. Rotation matrices are converted with
    scipy's ``Rotation.from_matrix``, which re-orthonormalises them: C3D stores rotations as float32,
    so the matrices are orthonormal only to ≈1e-7 and a C3D round trip is exact only to that.
    The global segment orientations are kept in ``motion.raw["segment_quaternions"]`` (F, S, 4)
    (file segment order, see :func:`segment_orientations`); translations are never changed.

``"angles"`` — Euler joint angles stored as POINT data (Vicon Plug-in-Gait)
    ``LHipAngles``, ``RKneeAngles``, … listed in ``POINT:ANGLES`` (labels ending in ``Angles`` when
    that parameter is absent), in degrees. A point is missing where it is NaN or its residual is
    negative. ``motion.values`` is the angle table (F, 3·J) exactly as read (component ``k`` of
    joint ``j`` in column ``3·j + k``), so a written file keeps every value that was not changed.

    Each joint has an intrinsic Euler *sequence* and the *axes of its three stored components*
    (Vicon, "Lower/Upper body angles as output from Plug-in Gait"): the components are, in turn,
    the angles about Y (flexion/tilt), X (ad/abduction, obliquity) and Z (rotation); the sequence
    is YXZ for every joint except the ankle (``*AnkleAngles``: sequence YZX, inversion about X''
    stored second, rotation about Z' stored third) and the wrist (``*WristAngles``: components and
    sequence XYZ). ``orders={"LAnkleAngles": "YZX"}`` overrides the sequence of a joint;
    ``orders={"LAnkleAngles": ("YZX", "YXZ")}`` gives the sequence and the stored axes.

    The quaternion is ``from_euler(sequence, angles, degrees=True)`` of the stored values taken in sequence order,
    **as stored, with no sign change**. Plug-in-Gait reports angles with anatomical signs, so that a
    positive value means the same motion on both sides: for left-side joints the second and third
    components (about X and Z) have the opposite sense to the right side, and some first components
    (knee flexion) the opposite sense to the axis. Negating the X and Z angles of a rotation is the
    same as mirroring it through the segment's sagittal (XZ) plane, so the quaternion of a left joint
    is the mirror image of its true rotation, and left and right joints doing the same motion get
    the same quaternion. It is a fixed, invertible map of the stored values, so cleanup works on it
    and a changed quaternion is written back as the nearest Euler triple in the same convention.

Writing (:func:`write_c3d`) copies the input file (``motion.path``, checked unchanged by its
SHA-256) and overwrites, in its data section, only the bytes of the changed cells: the header, every
group and parameter and every other value stay the input's own bytes (integer-format files stay
integer; a changed value there is rounded to ``POINT:SCALE``). An unchanged motion is a plain copy.
Intel files (float or integer storage) and DEC integer files are written; DEC float and MIPS files
are refused. ezc3d is used for reading only: its writer re-encodes a whole file (float32 storage, an
added ``EZC3D`` group and empty ``ROTATION`` group, renumbered ``DATA_START``, empty strings dropped).

Known ezc3d behaviours handled here: ezc3d reads a truncated file without error (fewer frames, or
garbage) and can abort the interpreter on some, so the file's header, parameter section and declared
data sizes are checked before ezc3d sees it (:func:`check_c3d_structure`), with the frame
count and analog samples per frame ezc3d itself derives (``POINT:FRAMES``, ``ANALOG:RATE`` /
``POINT:RATE``); parameter records that run past the parameter blocks the header declares but
end before the data are read, as ezc3d reads them, with a :class:`~mocap_clean.MocapWarning`; changed takes of more than
65,535 frames are refused (the header's 16-bit frame count; ezc3d's writer would truncate them);
rotations are stored as float32, so a changed pose is exact only to ≈6e-8 per matrix element. A NaN
point may carry residual 0; both NaN and a negative residual mark a gap.
"""

from __future__ import annotations

from .angles import angle_convention
from .reader import read_c3d
from .rotations import SegmentOrientations, segment_orientations
from .structure import MAX_C3D_FRAMES, check_c3d_structure
from .writer import _patch_angles as _patch_angles  # tests call it with altered structure info
from .writer import write_c3d

__all__ = [
    "MAX_C3D_FRAMES",
    "SegmentOrientations",
    "angle_convention",
    "check_c3d_structure",
    "read_c3d",
    "segment_orientations",
    "write_c3d",
]
