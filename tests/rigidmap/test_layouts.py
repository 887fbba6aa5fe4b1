"""Geometry of the node layouts in rigidmap.layouts: counts, norms, known angles, hemispheres, coverage."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from rigidmap import layouts, quaternion

PHI = (1 + math.sqrt(5)) / 2
POLYTOPES = ("600cell", "120cell", "union720", "rectified600")
SIZES = {"600cell": 120, "120cell": 600, "union720": 720, "rectified600": 720}


def s3_angles_deg(points):
    return np.degrees(layouts.nearest_neighbour_angles(points, metric="s3"))


def neighbour_counts(points, tol=1e-9):
    """How many points share the largest dot product with each point (its nearest neighbours)."""
    gram = points @ points.T
    np.fill_diagonal(gram, -np.inf)
    best = gram.max(axis=1, keepdims=True)
    return (np.abs(gram - best) < tol).sum(axis=1)


def assert_no_antipodal_pairs(points):
    gram = points @ points.T
    assert gram.min() > -1 + 1e-9, "a point and its antipode were both kept"


def as_set(points, decimals=9):
    return {tuple(row) for row in np.round(points, decimals) + 0.0}


quaternions = arrays(
    np.float64, (4,), elements=st.floats(-1, 1, allow_nan=False, allow_infinity=False)
).filter(lambda q: np.linalg.norm(q) > 0.1)


# --------------------------------------------------------------------------- every layout


@pytest.mark.parametrize("name", layouts.NAMES)
@pytest.mark.parametrize("hemisphere", [False, True])
def test_unit_norm_float64_and_count(name, hemisphere):
    n = 500 if name in ("osphere", "superfib") else None
    pts = layouts.get(name, n, hemisphere=hemisphere)
    assert pts.dtype == np.float64 and pts.ndim == 2 and pts.shape[1] == 4
    assert pts.flags.c_contiguous and pts.flags.writeable
    np.testing.assert_allclose(np.linalg.norm(pts, axis=1), 1.0, atol=1e-14)
    if name in SIZES:
        assert len(pts) == SIZES[name] // (2 if hemisphere else 1)
        assert len(pts) == layouts.count(name, hemisphere=hemisphere)
    elif name == "hopf":
        assert len(pts) == (72 if hemisphere else 144)
    if hemisphere:
        assert (pts[:, 0] >= -1e-12).all()


def test_get_returns_a_fresh_copy():
    a = layouts.get("600cell")
    a[:] = 0.0
    assert np.linalg.norm(layouts.get("600cell")[0]) == pytest.approx(1.0)


# --------------------------------------------------------------------------- polytopes


def test_600cell_is_the_binary_icosahedral_group():
    v = layouts.cell600()
    assert len(as_set(v)) == 120
    # Closed under the Hamilton product: every product of two vertices is again a vertex.
    products = quaternion.multiply(v[:, None, :], v[None, :, :]).reshape(-1, 4)
    assert np.max(products @ v.T, axis=1).min() == pytest.approx(1.0, abs=1e-12)
    assert as_set(-v) == as_set(v)
    assert (1.0, 0.0, 0.0, 0.0) in as_set(v)
    # The three coordinate families of the brief.
    abs_sorted = np.sort(np.abs(v), axis=1)
    families = {tuple(np.round(r, 9)) for r in abs_sorted}
    assert families == {
        (0.0, 0.0, 0.0, 1.0),
        (0.5, 0.5, 0.5, 0.5),
        tuple(np.round(np.array([0, 1 / PHI, 1, PHI]) / 2, 9)),
    }


def test_600cell_nearest_neighbours_36_deg_on_s3_and_72_deg_as_rotations():
    v = layouts.get("600cell")
    np.testing.assert_allclose(s3_angles_deg(v), 36.0, atol=1e-9)
    assert (neighbour_counts(v) == 12).all()
    # On a hemisphere no antipode is left, so the rotation-angle neighbour is the 36° one, doubled.
    half = layouts.get("600cell", hemisphere=True)
    np.testing.assert_allclose(np.degrees(layouts.nearest_neighbour_angles(half)), 72.0, atol=1e-9)
    # On the whole sphere every vertex's antipode is the same rotation: documented 0.
    np.testing.assert_allclose(layouts.nearest_neighbour_angles(v), 0.0, atol=1e-7)


def standard_120cell():
    """The textbook coordinates of the 120-cell (radius √8), built independently of the module."""
    fams_all = [(0, 0, 2, 2), (1, 1, 1, math.sqrt(5)), (PHI**-2, PHI, PHI, PHI)]
    fams_all.append((PHI**-1, PHI**-1, PHI**-1, PHI**2))
    fams_even = [(0, PHI**-2, 1, PHI**2), (0, PHI**-1, PHI, math.sqrt(5)), (PHI**-1, 1, PHI, 2)]
    even = [
        p
        for p in itertools.permutations(range(4))
        if sum(p[i] > p[j] for i in range(4) for j in range(i + 1, 4)) % 2 == 0
    ]
    pts = set()
    for fams, perms in ((fams_all, list(itertools.permutations(range(4)))), (fams_even, even)):
        for base in fams:
            for signs in itertools.product((1, -1), repeat=4):
                v = np.array(base, float) * signs
                for p in perms:
                    w = np.empty(4)
                    w[list(p)] = v
                    pts.add(tuple(np.round(w / math.sqrt(8), 12) + 0.0))
    return np.array(sorted(pts))


def test_120cell_counts_neighbours_and_edge_angle():
    """Nearest-neighbour angle of the 120-cell, derived.

    With circumradius R the 120-cell's edge is R·(3 − √5)/√8 = R/(√2·φ²) (e.g. the textbook
    coordinates: radius √8, edge 3 − √5). On S³ (R = 1) two neighbours at chord e are at the angle θ with
    cos θ = 1 − e²/2 = 1 − 1/(4φ⁴) = 1 − (7 − 3√5)/8 = (1 + 3√5)/8, θ = 15.5225°.
    """
    v = layouts.get("120cell")
    assert v.shape == (600, 4)
    assert len(as_set(v)) == 600
    np.testing.assert_allclose(np.linalg.norm(v, axis=1), 1.0, atol=1e-15)
    assert (neighbour_counts(v) == 4).all()
    expected = math.degrees(math.acos((1 + 3 * math.sqrt(5)) / 8))
    assert expected == pytest.approx(15.5225, abs=1e-4)
    np.testing.assert_allclose(s3_angles_deg(v), expected, atol=1e-9)
    assert as_set(-v) == as_set(v)


def test_120cell_is_congruent_to_the_textbook_coordinates():
    std = standard_120cell()
    assert std.shape == (600, 4)
    np.testing.assert_allclose(np.linalg.norm(std, axis=1), 1.0, atol=1e-12)
    ours = layouts.cell120()
    # Both are vertex-transitive, so the sorted dots from any one vertex identify the shape.
    np.testing.assert_allclose(np.sort(ours @ ours[0]), np.sort(std @ std[0]), atol=1e-9)
    np.testing.assert_allclose(np.sort(ours @ ours[17]), np.sort(std @ std[0]), atol=1e-9)


def test_120cell_is_dual_to_the_600cell():
    """Each 120-cell vertex is a cell centre: its 4 nearest 600-cell vertices are mutually 36° apart."""
    v600, v120 = layouts.cell600(), layouts.cell120()
    nearest4 = np.argsort(-(v120 @ v600.T), axis=1)[:, :4]
    tetra = v600[nearest4]  # (600, 4, 4)
    gram = np.einsum("cik,cjk->cij", tetra, tetra)
    off = gram[:, ~np.eye(4, dtype=bool)]
    np.testing.assert_allclose(off, PHI / 2, atol=1e-12)  # cos 36°
    assert len({tuple(sorted(row)) for row in nearest4.tolist()}) == 600


def test_union720_both_polytopes_together():
    u = layouts.get("union720")
    assert u.shape == (720, 4)
    np.testing.assert_array_equal(u[:120], layouts.cell600())
    np.testing.assert_array_equal(u[120:], layouts.cell120())
    assert len(as_set(u)) == 720
    # A 600-cell vertex is the centre of a dodecahedral cell of the 120-cell: its nearest 120-cell
    # vertices are at cos = (1 + 3c)/√(4 + 12c) = √(1 + 3c)/2 with c = cos 36° = φ/2, i.e. 22.24°.
    to_120 = np.degrees(np.arccos(np.clip((u[:120] @ u[120:].T).max(axis=1), -1, 1)))
    np.testing.assert_allclose(
        to_120, math.degrees(math.acos(math.sqrt(1 + 1.5 * PHI) / 2)), atol=1e-6
    )
    counts = neighbour_counts(u)
    assert (counts[:120] == 20).all()  # the 20 vertices of the surrounding dodecahedron
    assert (counts[120:] == 4).all()
    assert s3_angles_deg(u).min() == pytest.approx(15.5225, abs=1e-4)


def test_rectified600_uniform_edge_midpoints():
    """Midpoints m = (a+b)/|a+b| of two edges of one face: cos = (1 + 3c)/(2 + 2c), c = φ/2."""
    r = layouts.get("rectified600")
    assert r.shape == (720, 4)
    assert len(as_set(r)) == 720
    expected = math.degrees(math.acos((1 + 1.5 * PHI) / (2 + PHI)))
    assert expected == pytest.approx(18.6994, abs=1e-4)
    np.testing.assert_allclose(s3_angles_deg(r), expected, atol=1e-9)
    assert (neighbour_counts(r) == 10).all()  # vertex figure: pentagonal prism
    # Every point is the midpoint of a 600-cell edge: its two nearest vertices are 36° apart.
    v = layouts.cell600()
    top2 = np.sort(r @ v.T, axis=1)[:, -2:]
    np.testing.assert_allclose(top2, math.cos(math.radians(18.0)), atol=1e-12)


# --------------------------------------------------------------------------- hemispheres


@pytest.mark.parametrize("name", [*POLYTOPES, "hopf"])
def test_hemisphere_keeps_one_of_each_antipodal_pair(name):
    whole = layouts.get(name)
    half = layouts.get(name, hemisphere=True)
    assert len(half) * 2 == len(whole)
    assert (half[:, 0] >= 0.0).all()
    assert_no_antipodal_pairs(half)
    assert as_set(np.vstack([half, -half])) == as_set(whole)


def test_600cell_equator_ties_are_split():
    v = layouts.get("600cell")
    equator = v[v[:, 0] == 0.0]
    assert len(equator) > 0 and len(equator) % 2 == 0
    half = layouts.get("600cell", hemisphere=True)
    kept = half[half[:, 0] == 0.0]
    assert len(kept) == len(equator) // 2
    assert_no_antipodal_pairs(kept)


@settings(max_examples=25, deadline=None)
@given(pole=quaternions, name=st.sampled_from([*POLYTOPES, "hopf"]))
def test_pole_is_an_isometry_and_hemisphere_follows_it(pole, name):
    p = pole / np.linalg.norm(pole)
    half = layouts.get(name, hemisphere=True, pole=pole)
    assert len(half) == len(layouts.get(name)) // 2
    assert (half @ p >= -1e-12).all()
    assert_no_antipodal_pairs(half)
    ref = layouts.get(name, hemisphere=True)
    np.testing.assert_allclose(half, quaternion.multiply(p, ref), atol=1e-15)
    np.testing.assert_allclose(np.sort(s3_angles_deg(half)), np.sort(s3_angles_deg(ref)), atol=1e-6)
    # The general mask agrees with how get() split the sphere.
    whole = layouts.get(name, pole=pole)
    assert layouts.hemisphere_mask(whole, p).sum() == len(half)


@pytest.mark.parametrize("name", ["osphere", "superfib"])
@pytest.mark.parametrize("n", [100, 1000, 2000])
def test_hemisphere_of_spirals_and_samples_keeps_about_n(name, n):
    half = layouts.get(name, n, hemisphere=True, seed=3)
    full = layouts.get(name, 2 * n, seed=3)
    assert (half[:, 0] >= 0).all()
    assert as_set(half) <= as_set(full)
    assert len(half) == int((full[:, 0] > 0).sum())
    if name == "superfib":
        assert abs(len(half) - n) <= 5
    else:
        assert abs(len(half) - n) <= 4 * math.sqrt(n / 2)  # Binomial(2n, 1/2)


# --------------------------------------------------------------------------- spirals and samples


def test_superfib_constants_and_formula():
    roots = np.roots([1, 0, 0, -1, -4])  # ψ⁴ = ψ + 4
    psi = max(r.real for r in roots if abs(r.imag) < 1e-12)
    assert psi == pytest.approx(layouts.SUPERFIB_PSI, abs=1e-14)
    n = 7
    pts = layouts.superfib(n)
    s = 3 + 0.5
    r, big_r = math.sqrt(s / n), math.sqrt(1 - s / n)
    a, b = 2 * math.pi * s / math.sqrt(2), 2 * math.pi * s / layouts.SUPERFIB_PSI
    expected = [r * math.sin(a), r * math.cos(a), big_r * math.sin(b), big_r * math.cos(b)]
    np.testing.assert_allclose(pts[3], expected, atol=1e-14)


def test_superfib_is_deterministic_and_osphere_is_seeded():
    np.testing.assert_array_equal(
        layouts.get("superfib", 300), layouts.get("superfib", 300, seed=9)
    )
    a = layouts.get("osphere", 300, seed=1)
    np.testing.assert_array_equal(a, layouts.get("osphere", 300, seed=1))
    assert not np.allclose(a, layouts.get("osphere", 300, seed=2))
    np.testing.assert_array_equal(a, quaternion.random(300, seed=1))


def test_superfib_covers_better_than_osphere():
    """Covering radius (rotation angle, 200,000 seeded probes) at n = 2000, whole sphere.

    Measured: superfib 17.8°, osphere 25.1°; on the hemisphere (n ≈ 2000) 22.9° against 25.3°.
    """
    sf = layouts.covering_radius(layouts.get("superfib", 2000))
    os_ = layouts.covering_radius(layouts.get("osphere", 2000))
    assert math.degrees(sf) == pytest.approx(17.8, abs=0.7)
    assert math.degrees(os_) == pytest.approx(25.1, abs=2.5)
    assert sf < 0.8 * os_
    sf_h = layouts.covering_radius(layouts.get("superfib", 2000, hemisphere=True))
    os_h = layouts.covering_radius(layouts.get("osphere", 2000, hemisphere=True))
    assert sf_h < os_h
    # Spreads: the spiral never puts two points as close as random sampling does.
    assert layouts.nearest_neighbour_angles(layouts.get("superfib", 2000)).min() > math.radians(10)
    assert layouts.nearest_neighbour_angles(layouts.get("osphere", 2000)).min() < math.radians(5)


def test_hemisphere_layout_covers_aligned_data_more_densely():
    """Hemisphere-aligned data inside a 90° cone, seen with the S³ angle (no sign flips).

    Measured (36,678 probes in the cone, seed 1), superfib covering radius, whole sphere against
    hemisphere at equal n: n=720: 17.3° vs 13.3°; n=2000: 11.8° vs 10.2°.
    """
    probes = quaternion.random(200_000, seed=1)
    probes = probes * np.where(probes[:, :1] < 0, -1.0, 1.0)
    cone = probes[quaternion.angle(probes, quaternion.identity()) <= math.radians(90)]
    for n in (720, 2000):
        whole = layouts.covering_radius(layouts.get("superfib", n), probes=cone, metric="s3")
        half = layouts.covering_radius(
            layouts.get("superfib", n, hemisphere=True), probes=cone, metric="s3"
        )
        assert half < 0.9 * whole


def test_covering_radius_of_the_600cell_matches_its_deep_hole():
    """The deepest hole of the 600-cell is a cell centre, 22.24° from the vertices: 44.48° rotation."""
    est = math.degrees(layouts.covering_radius(layouts.get("600cell"), n_probe=100_000))
    hole = 2 * math.degrees(math.acos(math.sqrt(1 + 1.5 * PHI) / 2))
    assert hole - 1.0 < est <= hole + 1e-9
    # Probing exactly at the holes (the dual vertices) recovers it.
    exact = layouts.covering_radius(layouts.get("600cell"), probes=layouts.cell120())
    assert math.degrees(exact) == pytest.approx(hole, abs=1e-6)


# --------------------------------------------------------------------------- hopf


@pytest.mark.parametrize("r", [0, 1, 2])
def test_hopf_counts_and_spread(r):
    grid = layouts.hopf(r)
    assert grid.shape == (72 * 8**r, 4)
    assert len(as_set(grid)) == len(grid)
    np.testing.assert_allclose(np.linalg.norm(grid, axis=1), 1.0, atol=1e-14)
    assert (grid[:, 1] > 0).all()  # ψ/2 in (0, π): one representative per rotation
    assert_no_antipodal_pairs(grid)
    half = layouts.get("hopf", 72 * 8**r, hemisphere=True)
    whole = layouts.get("hopf", 144 * 8**r)
    assert len(half) == 72 * 8**r and len(whole) == 144 * 8**r
    assert as_set(np.vstack([half, -half])) == as_set(np.vstack([grid, -grid]))
    # Nearly uniform: nearest-neighbour rotation angles within 15% of each other, and they halve
    # with each refinement (60°, 30°, 15° at most).
    nn = np.degrees(layouts.nearest_neighbour_angles(half))
    assert nn.max() == pytest.approx(60.0 / 2**r, rel=1e-9)
    assert nn.min() > 0.8 * nn.max()


def test_hopf_resolution_rounds_to_the_nearest_count():
    assert layouts.hopf_resolution(72, hemisphere=True) == 0
    assert layouts.hopf_resolution(576, hemisphere=True) == 1
    assert layouts.hopf_resolution(1000, hemisphere=True) == 1
    assert layouts.hopf_resolution(2000, hemisphere=True) == 2
    assert layouts.hopf_resolution(10, hemisphere=True) == 0
    assert layouts.hopf_resolution(1152) == 1
    assert len(layouts.get("hopf", 5000, hemisphere=True)) == 4608
    assert layouts.count("hopf", 5000, hemisphere=True) == 4608
    assert len(layouts.get("hopf")) == 144


def test_hopf_covering_radius_halves_per_level():
    radii = [layouts.covering_radius(layouts.hopf(r), n_probe=50_000) for r in range(3)]
    for coarse, fine in itertools.pairwise(radii):
        assert 0.4 < fine / coarse < 0.6


@pytest.mark.parametrize("nside", [1, 2, 4])
def test_healpix_centres(nside):
    theta, phi = layouts.healpix_centres(nside)
    assert theta.shape == phi.shape == (12 * nside**2,)
    z = np.cos(theta)
    rings, counts = np.unique(np.round(z, 12), return_counts=True)
    assert len(rings) == 4 * nside - 1
    expected = [min(i, nside, 4 * nside - i) * 4 for i in range(1, 4 * nside)]
    np.testing.assert_array_equal(counts[::-1], expected)  # unique sorts z ascending: reverse
    np.testing.assert_allclose(np.sort(z), -np.sort(z)[::-1], atol=1e-12)
    xyz = np.stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), z], axis=1)
    np.testing.assert_allclose(xyz.mean(axis=0), 0.0, atol=1e-12)
    assert len(as_set(np.hstack([xyz, np.zeros((len(z), 1))]))) == len(z)
    if nside == 2:  # first ring of Górski et al.: z = 1 − 1/12, φ = π/4 + kπ/2
        first = np.isclose(z, 1 - 1 / 12)
        np.testing.assert_allclose(np.sort(phi[first]), np.pi / 4 + np.arange(4) * np.pi / 2)


# --------------------------------------------------------------------------- errors


def test_unknown_name_lists_valid_names():
    with pytest.raises(ValueError, match="valid names: 600cell, 120cell, union720") as err:
        layouts.get("icosahedron")
    assert "hopf" in str(err.value)


@pytest.mark.parametrize("n", [None, 0, -3, 2.5, True, "10"])
def test_bad_n_for_sized_layouts(n):
    with pytest.raises(ValueError, match="superfib"):
        layouts.get("superfib", n)


def test_fixed_layouts_reject_another_size():
    assert len(layouts.get("600cell", 120)) == 120
    assert len(layouts.get("600cell", 60, hemisphere=True)) == 60
    with pytest.raises(ValueError, match="fixed size of 120"):
        layouts.get("600cell", 100)


@pytest.mark.parametrize("pole", [(1, 0, 0), (0, 0, 0, 0), (np.nan, 0, 0, 1)])
def test_bad_pole(pole):
    with pytest.raises(ValueError, match="pole"):
        layouts.get("600cell", hemisphere=True, pole=pole)


def test_geometry_helpers_validate_input():
    with pytest.raises(ValueError, match=r"shape \(N, 4\)"):
        layouts.nearest_neighbour_angles(np.zeros((5, 3)))
    with pytest.raises(ValueError, match="at least 2"):
        layouts.nearest_neighbour_angles(np.array([[1.0, 0, 0, 0]]))
    with pytest.raises(ValueError, match="metric"):
        layouts.nearest_neighbour_angles(layouts.cell600(), metric="chord")
    with pytest.raises(ValueError, match="metric"):
        layouts.covering_radius(layouts.cell600(), metric="chord")
