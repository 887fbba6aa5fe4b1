"""Fuzz the C3D and BVH readers with mutated real files: only MocapError, no crash, no hang.

Each input is a mutated copy (:mod:`lab.mutations`) of a real capture in ``../shared/data`` or a
fixture, read by ``read_c3d`` or ``read_bvh`` in a worker process. The parent waits at most
``--timeout`` seconds per input (a hang: the worker is killed and restarted); a worker that dies
(a segfault or abort in a native library) is a crash and is restarted too. Printed: per format,
the inputs, how many read, how many raised a MocapError subclass, the other exceptions (type,
count and one example: the mutation kind, source and message), crashes and hangs.

Run: ``python benchmarks/fuzz_readers.py [--n 5000] [--seed 0] [--timeout 10] [--format c3d bvh]``
(``--save DIR`` keeps the inputs that did not end in a read or a MocapError).
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import random
import sys
import tempfile
import time
import traceback
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from lab.mutations import C3DLayout, mutate_bvh, mutate_c3d  # noqa: E402

SHARED = ROOT.parent / "shared" / "data"


def sources(fmt: str) -> list[Path]:
    pattern = f"**/*.{fmt}"
    found = sorted(SHARED.glob(pattern)) + sorted((ROOT / "fixtures").glob(pattern))
    return [p for p in found if p.stat().st_size < 2_000_000 or fmt == "c3d"]


def _worker(conn, workdir: str) -> None:
    import warnings

    from mocap_clean.errors import MocapError
    from mocap_clean.io.bvh import read_bvh
    from mocap_clean.io.c3d import read_c3d

    readers = {"c3d": read_c3d, "bvh": read_bvh}
    warnings.simplefilter("ignore")
    while True:
        job = conn.recv()
        if job is None:
            return
        fmt, data = job
        path = Path(workdir) / f"input.{fmt}"
        path.write_bytes(data)
        try:
            readers[fmt](path)
            conn.send(("read", ""))
        except MocapError:
            conn.send(("MocapError", ""))
        except Exception as exc:
            last = traceback.extract_tb(exc.__traceback__)[-1]
            where = f"{Path(last.filename).name}:{last.lineno}"
            conn.send((type(exc).__name__, f"{str(exc).splitlines()[0][:150]} [{where}]"))


class Runner:
    """One worker process, restarted after a crash or a hang."""

    def __init__(self, workdir: str, timeout: float) -> None:
        self.workdir = workdir
        self.timeout = timeout
        self.proc = None
        self.conn = None
        self._start()

    def _start(self) -> None:
        ctx = mp.get_context("spawn")
        self.conn, child = ctx.Pipe()
        self.proc = ctx.Process(target=_worker, args=(child, self.workdir), daemon=True)
        self.proc.start()
        child.close()

    def run(self, fmt: str, data: bytes) -> tuple[str, str]:
        self.conn.send((fmt, data))
        if not self.conn.poll(self.timeout):
            self.proc.kill()
            self.proc.join()
            self._start()
            return "hang", f"no answer in {self.timeout:g} s"
        try:
            return self.conn.recv()
        except EOFError:
            self.proc.join()
            code = self.proc.exitcode
            self._start()
            return "crash", f"worker exit code {code}"

    def close(self) -> None:
        self.conn.send(None)
        self.proc.join(5)


def fuzz(fmt: str, n: int, seed: int, runner: Runner, save: Path | None) -> dict:
    rnd = random.Random(f"{fmt}-{seed}")
    srcs = [(p, p.read_bytes()) for p in sources(fmt)]
    layouts = {p: C3DLayout(d) for p, d in srcs} if fmt == "c3d" else {}
    outcomes: Counter[str] = Counter()
    kinds: Counter[str] = Counter()
    examples: dict[str, str] = {}
    t0 = time.perf_counter()
    for i in range(n):
        path, data = rnd.choice(srcs)
        if fmt == "c3d":
            kind, mutant = mutate_c3d(data, rnd, layout=layouts[path])
        else:
            kind, mutant = mutate_bvh(data, rnd)
        kinds[kind] += 1
        outcome, message = runner.run(fmt, mutant)
        outcomes[outcome] += 1
        if outcome not in ("read", "MocapError"):
            examples.setdefault(outcome, f"{kind} of {path.name}: {message}")
            if save is not None:
                (save / f"{fmt}_{i:05d}_{outcome}_{kind}.{fmt}").write_bytes(mutant)
    return {
        "inputs": n,
        "outcomes": outcomes,
        "kinds": kinds,
        "examples": examples,
        "sources": [p.name for p, _ in srcs],
        "seconds": time.perf_counter() - t0,
    }


def report(fmt: str, r: dict) -> None:
    o = r["outcomes"]
    other = {k: v for k, v in o.items() if k not in ("read", "MocapError", "crash", "hang")}
    print(
        f"{fmt.upper()}: {r['inputs']} inputs from {len(r['sources'])} files ({r['seconds']:.0f} s)"
    )
    print(f"  read without error   {o['read']}")
    print(f"  MocapError           {o['MocapError']}")
    print(f"  other exceptions     {sum(other.values())}")
    for name, count in sorted(other.items()):
        print(f"    {name}: {count}, e.g. {r['examples'][name]}")
    print(
        f"  crashes              {o['crash']}"
        + (f" ({r['examples']['crash']})" if o["crash"] else "")
    )
    print(f"  hangs                {o['hang']}")
    print("  kinds: " + ", ".join(f"{k} {v}" for k, v in sorted(r["kinds"].items())))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=5000, help="mutated inputs per format")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--timeout", type=float, default=10.0, help="seconds per input (hang)")
    ap.add_argument("--format", nargs="+", default=["c3d", "bvh"], choices=["c3d", "bvh"])
    ap.add_argument("--save", type=Path, help="folder for the inputs that escaped or crashed")
    args = ap.parse_args(argv)
    if args.save is not None:
        args.save.mkdir(parents=True, exist_ok=True)
    bad = 0
    with tempfile.TemporaryDirectory(prefix="fuzz_readers_") as d:
        runner = Runner(d, args.timeout)
        try:
            for fmt in args.format:
                r = fuzz(fmt, args.n, args.seed, runner, args.save)
                report(fmt, r)
                bad += r["inputs"] - r["outcomes"]["read"] - r["outcomes"]["MocapError"]
        finally:
            runner.close()
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
