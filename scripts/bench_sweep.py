#!/usr/bin/env python3
"""Speed-up of the property sweep with 1 and 2 local workers: scripts/bench_sweep.py [--n 40] [--seed 0].

Runs the same N scenarios (ehm.sim.sweep_exec backends) on the local multiprocessing pool and on a
dask.distributed LocalCluster (loopback, single-threaded worker processes), each with 1 and 2 workers. The
pool or cluster is started and every worker runs one untimed warm-up scenario first (imports, numba's
compile caches), so the table shows the steady state a long sweep has, plus the start-up separately: wall
time, scenarios per second, speed-up against the same backend with 1 worker, and the dask/local ratio.
Every configuration must give the same results (checked; exit code 1 if not). Run it at low priority on
a shared machine (nice -n 10): the numbers are those of the machine as loaded.
"""

from __future__ import annotations

import _venv  # noqa: F401,E402  (re-executes with the workspace's .venv if needed)

import argparse
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from ehm.sim.sweep import SweepRanges  # noqa: E402
from ehm.sim.sweep_exec import comparable, open_backend  # noqa: E402


def timed(seed: int, n: int, ranges: SweepRanges, **backend) -> tuple[float, float, list[dict]]:
    """(start-up + warm-up [s], timed run [s], results sorted by index)."""
    t0 = time.perf_counter()
    with open_backend(**backend) as be:
        be.warm(seed, n, ranges)   # index n is not part of the timed set
        t1 = time.perf_counter()
        res = sorted(be.results(seed, list(range(n)), ranges), key=lambda r: r["index"])
        t2 = time.perf_counter()
    return t1 - t0, t2 - t1, res


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=40, help="scenarios per configuration (default 40)")
    ap.add_argument("--seed", type=int, default=0, help="sweep seed (default 0)")
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2], help="worker counts (default 1 2)")
    a = ap.parse_args(argv)
    if a.n < 1 or any(w < 1 for w in a.workers):
        print("[bench_sweep] error: --n and --workers must be >= 1", file=sys.stderr)
        return 2
    ranges = SweepRanges()
    rows, ref, same = [], None, True
    for backend in ("local", "dask"):
        for w in a.workers:
            kw = {"backend": backend, "workers": w} | ({"scheduler": "local"} if backend == "dask" else {})
            start, wall, res = timed(a.seed, a.n, ranges, **kw)
            cmp = [comparable(r) for r in res]
            ref = ref or cmp
            same &= cmp == ref
            rows.append((backend, w, wall, sum(r["wall_time"] for r in res), start))
            print(f"[bench_sweep] {backend} x{w}: {wall:.1f} s (start-up and warm-up {start:.1f} s)",
                  file=sys.stderr, flush=True)
    base = {b: next(r[2] for r in rows if r[0] == b and r[1] == min(a.workers)) for b in ("local", "dask")}
    local_wall = {r[1]: r[2] for r in rows if r[0] == "local"}
    print(f"property sweep, {a.n} scenarios (seed {a.seed}), {os.cpu_count()} CPUs, load average "
          f"{os.getloadavg()[0]:.1f} at the end")
    print(f"{'backend':<22} {'workers':>7} {'wall [s]':>9} {'scen/s':>7} {'speed-up':>9} {'vs local':>9} "
          f"{'sum of runs [s]':>16} {'start-up [s]':>13}")
    for backend, w, wall, cpu, start in rows:
        name = "multiprocessing pool" if backend == "local" else "dask LocalCluster"
        print(f"{name:<22} {w:>7} {wall:9.1f} {a.n / wall:7.2f} {base[backend] / wall:8.2f}x "
              f"{wall / local_wall[w]:8.2f}x {cpu:16.1f} {start:13.1f}")
    print(f"results identical across all configurations: {'yes' if same else 'NO'}")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
