"""BVH reader and writer: own parser, vectorised over the MOTION block, lossless round trip.

Reading keeps what a writer needs to reproduce the file: the header text exactly as read (HIERARCHY,
``MOTION``, ``Frames:`` and ``Frame Time:`` lines), the MOTION block as its original bytes, and the
byte offset of every frame row in it. A write of an unmodified motion is therefore the input file
byte for byte; a write after :meth:`Motion.replace_rotations` splices new text into the changed
rotation cells only, so every other value keeps its original text and every separator stays as it
was.

Reading
    The header is parsed line by line (names may hold spaces and colons; keywords, braces,
    OFFSET and CHANNELS are checked as they come). The MOTION block is read in one call to
    ``np.loadtxt`` (numpy's C reader: every field must be a number, every row as wide as the
    first) plus one vectorised pass over its newlines for the row offsets; only if that fails is
    the block walked again, chunk by chunk and then line by line, to name the first bad line and
    token. Euler angles become quaternions in closed form, in blocks of frames.

Line endings
    Lines end at ``\\n``; a ``\\r`` before it belongs to the line ending. Everything read is written
    back with its own line ending (a file with mixed endings keeps them mixed). Only where the
    writer has to add a line break — a row that was the file's last line without a newline written
    before another row, or a file written from scratch — it uses ``raw["newline"]`` (the ending of
    the file's first line) or ``"\\n"`` for a new file.

Errors are :class:`~mocap_clean.errors.ParseError` naming the file and the 1-based line.
"""

from __future__ import annotations

from .reader import read_bvh
from .writer import write_bvh

__all__ = ["read_bvh", "write_bvh"]
