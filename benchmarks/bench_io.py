"""BVH reading and writing, side by side: bvhio, mocap_clean's read_bvh/write_bvh, a bare numpy parse.

Builds (in a temporary folder) a ~100,000-frame BVH by repeating the MOTION block of
``../shared/data/bvh/cmu_01_01.bvh`` (36 times, ``Frames:`` fixed), then times in one run:

* ``bvhio.readAsBvh`` (the fastest bvhio entry point; it builds per-joint keyframe objects),
* ``mocap_clean.io.bvh.read_bvh`` (header + vectorised MOTION parse + quaternions + continuity),
* three bare numpy parses of the same numbers: ``np.array(block.split(), dtype=float)``,
  ``np.fromstring(block, sep=" ")`` and ``np.loadtxt(io.BytesIO(block), comments=None)`` (C-level;
  the ratio is also given against whichever is fastest in the run),
* peak traced memory (tracemalloc) of ``read_bvh`` against the size of its parsed arrays
  (``values`` + ``quaternions`` + ``valid`` + ``changed``), and what the Motion keeps besides,
* ``write_bvh``: unchanged (byte-identical) and after replacing 1 % and 10 % of the rotation cells.

Medians of ``--repeat`` runs (default 3); bvhio runs ``--bvhio-repeat`` times (default 1: slow).
Run: ``python benchmarks/bench_io.py [--repeat 3] [--bvhio-repeat 1] [--copies 36]``.
"""

from __future__ import annotations

import argparse
import gc
import io
import statistics
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from mocap_clean.io.bvh import read_bvh, write_bvh  # noqa: E402
from mocap_clean.io.bvh.writer import _token_bounds  # noqa: E402
from rigidmap import quaternion as Q  # noqa: E402

SOURCE = ROOT.parent / "shared" / "data" / "bvh" / "cmu_01_01.bvh"


def build_long_file(folder: Path, copies: int) -> tuple[Path, bytes, int]:
    """Repeat the MOTION rows of the source ``copies`` times; return (path, number block, frames)."""
    m = read_bvh(SOURCE)
    header = m.raw["header"]
    body = m.raw["body"]
    if not body.endswith(b"\n"):
        body += b"\n"
    frames = m.n_frames * copies
    a, b = m.raw["frames_span"]
    header = header[:a] + str(frames) + header[b:]
    block = body * copies
    path = folder / "long.bvh"
    path.write_bytes(header.encode() + block)
    return path, block, frames


def median_time(fn, repeat: int) -> tuple[float, list[float]]:
    times = [timed(fn) for _ in range(repeat)]
    return statistics.median(times), times


def timed(fn) -> float:
    gc.collect()
    t = time.perf_counter()
    fn()
    return time.perf_counter() - t


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--bvhio-repeat", type=int, default=1)
    ap.add_argument("--copies", type=int, default=36)
    args = ap.parse_args()
    if not SOURCE.exists():
        sys.exit(f"{SOURCE} not found (../shared/data is needed for this benchmark)")

    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        path, block, frames = build_long_file(folder, args.copies)
        size_mb = path.stat().st_size / 1e6
        print(
            f"file: {frames} frames, {size_mb:.1f} MB ({args.copies} × the MOTION block of {SOURCE.name})"
        )
        rows = []

        import importlib.util

        has_bvhio = importlib.util.find_spec("bvhio") is not None
        t = {"split": [], "fromstring": [], "loadtxt": [], "ours": [], "bvhio": []}
        # interleaved rounds, so that the (noisy, shared) machine treats every reader alike
        for r in range(max(args.repeat, args.bvhio_repeat)):
            if r < args.repeat:
                t["split"].append(timed(lambda: np.array(block.split(), dtype=float)))
                t["fromstring"].append(timed(lambda: np.fromstring(block, sep=" ")))
                t["loadtxt"].append(
                    timed(lambda: np.loadtxt(io.BytesIO(block), comments=None, ndmin=2))
                )
                t["ours"].append(timed(lambda: read_bvh(path)))
            if has_bvhio and r < args.bvhio_repeat:
                import bvhio

                t["bvhio"].append(timed(lambda: bvhio.readAsBvh(str(path))))
        med = {k: statistics.median(v) if v else float("nan") for k, v in t.items()}
        t_split, t_fromstring, t_ours, t_bvhio = (
            med["split"], med["fromstring"], med["ours"], med["bvhio"]
        )  # fmt: skip
        ours_all, bvhio_all = t["ours"], t["bvhio"]
        motion = read_bvh(path)
        ref = np.fromstring(block, sep=" ").reshape(frames, -1)
        assert np.array_equal(ref, motion.values), "read_bvh values differ from the bare parse"
        del ref

        rows.append(("bvhio.readAsBvh", t_bvhio, len(bvhio_all)))
        rows.append(("read_bvh (ours)", t_ours, len(ours_all)))
        rows.append(("np.array(block.split(), float)", t_split, len(t["split"])))
        rows.append(('np.fromstring(block, sep=" ")', t_fromstring, len(t["fromstring"])))
        rows.append(("np.loadtxt(BytesIO(block))", med["loadtxt"], len(t["loadtxt"])))

        # peak memory of one read
        gc.collect()
        tracemalloc.start()
        m2 = read_bvh(path)
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        parsed = m2.values.nbytes + m2.quaternions.nbytes + m2.valid.nbytes + m2.changed.nbytes
        kept = len(m2.raw["body"]) + m2.raw["row_starts"].nbytes + len(m2.raw["header"])
        # what the token text would cost in the other designs (measured on this file)
        n_tok = m2.values.size
        starts, ends = _token_bounds(
            np.frombuffer(m2.raw["body"], np.uint8),
            m2.raw["row_starts"][:-1],
            m2.raw["row_starts"][1:],
            m2.values.shape[1],
        )
        max_len = int((ends - starts).max())
        del m2, starts, ends

        # writing
        out = folder / "out.bvh"
        t_write, _ = median_time(lambda: write_bvh(motion, out, overwrite=True), args.repeat)
        assert out.read_bytes() == path.read_bytes(), "unchanged write is not byte-identical"
        rng = np.random.default_rng(0)
        edits = []
        for frac in (0.01, 0.10):
            n_cells = int(frames * motion.n_joints * frac)
            cell = rng.choice(frames * motion.n_joints, n_cells, replace=False)
            fr, jo = np.divmod(cell, motion.n_joints)
            axis = rng.normal(size=(n_cells, 3))
            new_q = Q.multiply(motion.quaternions[fr, jo], Q.exp_map(0.05 * axis))
            changed = motion.replace_rotations(fr, jo, new_q)
            t_w, _ = median_time(lambda c=changed: write_bvh(c, out, overwrite=True), args.repeat)
            back = read_bvh(out)
            err = np.degrees(Q.angle(back.quaternions[fr, jo], new_q)).max()
            edits.append((frac, n_cells, t_w, err))
            del changed, back

        print()
        print(f"{'reader':34s} {'median s':>9s} {'runs':>5s}")
        for name, t, n in rows:
            print(f"{name:34s} {t:9.3f} {n:5d}")
        print(f"  (read_bvh runs: {', '.join(f'{x:.3f}' for x in ours_all)})")
        print()
        print(f"bvhio / read_bvh                        {t_bvhio / t_ours:6.1f}×  (target ≥ 10×)")
        print(f"read_bvh / np.array(split)              {t_ours / t_split:6.2f}   (target ≤ 2)")
        print(f"read_bvh / np.fromstring                {t_ours / t_fromstring:6.2f}")
        fastest = min(t_split, t_fromstring, med["loadtxt"])
        print(f"read_bvh / fastest bare numpy parse     {t_ours / fastest:6.2f}   (target ≤ 2)")
        print(
            f"peak traced memory of read_bvh          {peak / 1e6:7.1f} MB = "
            f"{peak / parsed:.2f} × parsed arrays ({parsed / 1e6:.1f} MB; target ≤ 3×)"
        )
        print(
            f"kept raw data (MOTION bytes + row offsets) {kept / 1e6:.1f} MB = "
            f"{kept / parsed:.2f} × parsed arrays"
        )
        print(
            f"token text designs ({n_tok} tokens, longest {max_len} bytes): "
            f"fixed-width S{max_len} array {n_tok * max_len / 1e6:.1f} MB (separators lost); "
            f"MOTION bytes + int32 start/end per token "
            f"{(len(block) + 8 * n_tok) / 1e6:.1f} MB; chosen: MOTION bytes + int64 row offsets "
            f"{kept / 1e6:.1f} MB (token bounds found at write time, only in edited rows)"
        )
        print(f"write_bvh unchanged (byte-identical)    {t_write:7.3f} s")
        for frac, n_cells, t_w, err in edits:
            print(
                f"write_bvh with {frac:.0%} of the (frame, joint) rotations changed "
                f"({n_cells} cells): {t_w:.3f} s; read-back error {err:.1e} deg"
            )


if __name__ == "__main__":
    main()
