"""A digest of everything the tool writes, to show that a change of structure changed no behaviour.

Runs the CLI (``train`` then ``clean``) on the bundled fixtures and on every capture in
``../shared/data`` (corrupted copies where a take is cleaned against its own skeleton), in both
methods, and the two estimators on the synthetic regions; then hashes the cleaned files (bytes),
the report tables (values, volatile columns dropped), the model arrays (bitwise) and the synthetic
outputs. Two trees are compared by running this once in each and diffing the JSON::

    PYTHONPATH=/path/to/tree python benchmarks/behaviour_snapshot.py --out /tmp/before
    python benchmarks/behaviour_snapshot.py --out /tmp/after
    python benchmarks/behaviour_snapshot.py --compare /tmp/before/digest.json /tmp/after/digest.json

``--methods local,paper`` names the CLI's two methods (the labels in the digest stay
``default``/``paper``, so digests of trees that name the project's method differently compare).
"""

from __future__ import annotations

import argparse
import hashlib
import io
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data"

# (case, training inputs, inputs to clean, corrupt the cleaned inputs, CLI extras)
CASES = [
    (
        "fixtures",
        ["fixtures/train"],
        ["fixtures/takes"],
        False,
        ["--nodes", "300", "--epochs", "10"],
    ),
    ("cmu", ["@bvh/cmu_01_01.bvh"], ["@bvh/cmu_12_01_walk.bvh", "@bvh/xia"], True, []),
    (
        "games105",
        ["@bvh/games105_walk60.bvh", "@bvh/games105_idle.bvh"],
        ["@bvh/games105_run_forward.bvh", "@bvh/games105_walk_and_turn_left.bvh"],
        True,
        ["--nodes", "500", "--epochs", "10"],
    ),
    ("theia", ["@c3d/theia_rotation_example.c3d"], ["@c3d/theia_rotation_example.c3d"], True, []),
    (
        "pig",
        ["@c3d/pig_motion3_ff.c3d"],
        ["@c3d/pig_motion3_ff.c3d", "@c3d/pig_plugin_sample09.c3d"],
        True,
        [],
    ),
    (
        "xsens",
        ["@tables/xsens_dot_pelvis_quat.csv"],
        ["@tables/xsens_dot_pelvis_quat.csv"],
        True,
        [],
    ),
    (
        "opensim",
        ["@tables/opensim_subject01_walk1_ik.mot"],
        ["@tables/opensim_subject01_walk1_ik.mot", "@tables/opensim_subject02_running_ik.mot"],
        True,
        [],
    ),
]
VOLATILE = ("second", "time", "_s", "path", "version", "created", "host", "worker", "duration")


def sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()[:16]


def resolve(item: str) -> Path:
    return DATA / item[1:] if item.startswith("@") else ROOT / item


def cli(*args: str) -> tuple[int, str]:
    run = subprocess.run(
        [sys.executable, "-m", "mocap_clean", *args],
        capture_output=True,
        text=True,
        env={**os.environ, "COLUMNS": "200"},
    )
    return run.returncode, run.stdout + run.stderr


def corrupt_copy(src: Path, dst_dir: Path, seed: int) -> Path:
    """The take with ~2 % of its cells rotated away (single frames and runs), seeded."""
    from mocap_clean import read_motion, write_motion
    from rigidmap import quaternion as quat

    m = read_motion(src)
    rng = np.random.default_rng(seed)
    frames, joints, quats = [], [], []
    for j in range(1, m.n_joints):
        ok = np.flatnonzero(m.valid[:, j])
        if ok.size < 10:
            continue
        for _ in range(max(1, ok.size // 200)):
            length = int(rng.choice([1, 1, 3, 8, 20]))
            start = int(rng.integers(1, max(2, m.n_frames - length - 1)))
            fr = np.arange(start, min(m.n_frames, start + length))
            fr = fr[m.valid[fr, j]]
            axis = rng.normal(size=3)
            rot = quat.exp_map(np.deg2rad(rng.uniform(45, 170)) * axis / np.linalg.norm(axis))
            frames.append(fr)
            joints.append(np.full(fr.size, j))
            quats.append(quat.multiply(m.quaternions[fr, j], rot))
    out = dst_dir / f"corrupt_{src.name}"
    if frames:
        m = m.replace_rotations(
            np.concatenate(frames), np.concatenate(joints), np.concatenate(quats)
        )
    write_motion(m, out)
    return out


def table_digest(path: Path) -> str:
    import pandas as pd

    df = pd.read_parquet(path)
    keep = [c for c in df.columns if not any(v in c.lower() for v in VOLATILE)]
    buf = io.StringIO()
    df[keep].to_csv(buf, index=False, float_format="%.17g")
    return sha(buf.getvalue().encode())


def model_digest(folder: Path) -> dict[str, str]:
    out = {}
    for f in sorted(folder.glob("*.npz")):
        with np.load(f, allow_pickle=False) as z:
            for k in sorted(z.files):
                a = z[k]
                out[f"{f.stem}/{k}"] = sha(
                    str(a.dtype).encode() + str(a.shape).encode() + a.tobytes()
                )
    return out


def run_case(case: tuple, methods: dict[str, str], work: Path) -> dict[str, str]:
    name, train, takes, corrupt, extra = case
    digest: dict[str, str] = {}
    train_paths = [resolve(t) for t in train]
    if not all(p.exists() for p in train_paths):
        return {f"{name}/skipped": "missing data"}
    inputs = work / name / "inputs"
    inputs.mkdir(parents=True, exist_ok=True)
    clean_inputs = []
    for i, t in enumerate(takes):
        p = resolve(t)
        files = sorted(p.iterdir()) if p.is_dir() else [p]
        for f in files:
            if f.suffix.lower() not in {".bvh", ".c3d", ".csv", ".mot", ".parquet"}:
                continue
            clean_inputs.append(corrupt_copy(f, inputs, seed=i) if corrupt and i == 0 else f)
    for label, method in methods.items():
        model = work / name / f"model_{label}"
        rc, text = cli(
            "train",
            *map(str, train_paths),
            "--out",
            str(model),
            "--method",
            method,
            "--jobs",
            "2",
            *extra,
        )
        digest[f"{name}/{label}/train_rc"] = str(rc)
        if rc:
            digest[f"{name}/{label}/train_error"] = (
                text.strip().splitlines()[-1] if text.strip() else ""
            )
            continue
        digest.update({f"{name}/{label}/model/{k}": v for k, v in model_digest(model).items()})
        out = work / name / f"cleaned_{label}"
        rc, text = cli(
            "clean",
            *map(str, clean_inputs),
            "--model",
            str(model),
            "--out",
            str(out),
            "--workers",
            "2",
        )
        digest[f"{name}/{label}/clean_rc"] = str(rc)
        for f in sorted(out.rglob("*")):
            if f.is_file():
                rel = f.relative_to(out).as_posix()
                digest[f"{name}/{label}/out/{rel}"] = (
                    table_digest(f) if f.suffix == ".parquet" else sha(f.read_bytes())
                )
    return digest


def synthetic_digest() -> dict[str, str]:
    import rigidmap
    from rigidmap import limits

    regions = {
        "cone90": limits.SwingCone(axis=(0, 0, 1), range_deg=90),
        "cone30": limits.SwingCone(axis=(0, 0, 1), range_deg=30),
    }
    if hasattr(rigidmap, "default_estimator"):  # RigidMap() is the paper's method
        makers = {"paper": lambda: rigidmap.RigidMap(seed=0)}
        makers["default"] = lambda: rigidmap.default_estimator(seed=0)
    else:
        makers = {"paper": lambda: rigidmap.RigidMap(method="paper", seed=0)}
        makers["default"] = lambda: rigidmap.RigidMap(seed=0)
    out = {}
    for rname, region in regions.items():
        train = limits.sample_virtual_limb(2000, region, kind="valid", seed=0).quaternions
        test = limits.sample_virtual_limb(3000, region, kind="mixed", seed=1).quaternions
        for label, make in makers.items():
            est = make().fit(train)
            res = est.correct(test, halvings=20)
            parts = [np.asarray(est.distance(test)), np.asarray(est.is_valid(test))]
            for field in ("quaternions", "valid", "resolved", "distance"):
                if hasattr(res, field):
                    parts.append(np.asarray(getattr(res, field)))
            out[f"synthetic/{rname}/{label}"] = sha(b"".join(p.tobytes() for p in parts))
    return out


def compare(a: Path, b: Path) -> int:
    da, db = json.loads(a.read_text()), json.loads(b.read_text())
    diff = sorted(k for k in da.keys() | db.keys() if da.get(k) != db.get(k))
    for k in diff:
        print(f"{k}: {da.get(k)} -> {db.get(k)}")
    print(f"{len(da)} entries before, {len(db)} after, {len(diff)} differ")
    return 1 if diff else 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--out", type=Path)
    ap.add_argument(
        "--methods",
        default="default,paper",
        help="CLI names of the project's and the paper's method",
    )
    ap.add_argument("--cases", default=",".join(c[0] for c in CASES) + ",synthetic")
    ap.add_argument("--compare", nargs=2, type=Path)
    args = ap.parse_args()
    if args.compare:
        return compare(*args.compare)
    local, paper = args.methods.split(",")
    methods = {"default": local, "paper": paper}
    wanted = set(args.cases.split(","))
    args.out.mkdir(parents=True, exist_ok=True)
    digest: dict[str, str] = {}
    for case in CASES:
        if case[0] in wanted:
            digest.update(run_case(case, methods, args.out))
            print(case[0], "done", flush=True)
    if "synthetic" in wanted:
        digest.update(synthetic_digest())
    (args.out / "digest.json").write_text(json.dumps(digest, indent=1, sort_keys=True))
    print(f"{len(digest)} entries -> {args.out / 'digest.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
