"""The nearest-neighbour searches of the method: antipodal-aware k-nearest search on unit quaternions.

:class:`NearestIndex` is a cKDTree on ``±points``: for unit vectors ``min(|x − p|, |x + p|)`` is
the antipodal-aware chord, and the rotation angle is ``4·asin(chord/2)``. :func:`nearest` builds
one for a single query batch. :class:`TreeIndex` gives the same answers, bit for bit, from a
compiled k-d tree (:mod:`rigidmap.neighbours.knn`). The compiled exact searches the maps and the
boundary share (bucket grid, principal-frame k-d tree, brute force) are in
:mod:`rigidmap.neighbours.kernels`.

Quaternions are ``(n, 4)`` arrays, scalar first, any sign; angles are radians.
"""

from __future__ import annotations

from rigidmap.neighbours.knn import TreeIndex
from rigidmap.neighbours.reference import NearestIndex, brute_force, nearest

__all__ = ["NearestIndex", "TreeIndex", "brute_force", "nearest"]
