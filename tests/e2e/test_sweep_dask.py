"""scripts/sweep.py on dask.distributed (issue 19, item 3): a real scheduler and worker processes
(``dask scheduler`` / ``dask worker`` on loopback), a sweep killed with SIGKILL half-way and resumed on
them, and a LocalCluster run (--dask) — each with the same results as the local multiprocessing run of
the same seed."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from ehm.config import REPO_ROOT
from ehm.sim.sweep_exec import LOG_NAME, comparable, read_log

PY = sys.executable
DASK = str(Path(sys.executable).with_name("dask"))
N, SEED = 6, 5


@pytest.fixture(scope="module")
def ranges(tmp_path_factory):
    f = tmp_path_factory.mktemp("ranges") / "fast.yaml"
    f.write_text("sweep:\n  duration: [1.0, 1.5]\n")
    return f


def _sweep(out, ranges, *extra, timeout=600):
    return subprocess.run([PY, str(REPO_ROOT / "scripts" / "sweep.py"), "--n", str(N), "--seed", str(SEED),
                           "--ranges", str(ranges), "--out", str(out), *extra],
                          capture_output=True, text=True, timeout=timeout, cwd=str(REPO_ROOT))


def _results(out) -> list[dict]:
    return [comparable(r) for r in json.loads((Path(out) / "summary.json").read_text())["results"]]


@pytest.fixture(scope="module")
def local_results(tmp_path_factory, ranges):
    out = tmp_path_factory.mktemp("local")
    r = _sweep(out, ranges, "--workers", "2")
    assert r.returncode in (0, 1), r.stderr
    res = _results(out)
    assert [x["index"] for x in res] == list(range(N))
    return res


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """``dask scheduler`` and ``dask worker`` (2 single-threaded worker processes) on 127.0.0.1."""
    d = tmp_path_factory.mktemp("cluster")
    sched_file = d / "scheduler.json"
    procs = []

    def start(*args, log):
        fh = open(d / log, "w")  # noqa: SIM115 - closed with the test
        procs.append((subprocess.Popen([DASK, *args], stdout=fh, stderr=subprocess.STDOUT, cwd=str(REPO_ROOT),
                                       start_new_session=True), fh))

    start("scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard", "--scheduler-file", str(sched_file),
          log="scheduler.log")
    deadline = time.monotonic() + 60
    while not sched_file.exists() and time.monotonic() < deadline:
        time.sleep(0.2)
    assert sched_file.exists(), (d / "scheduler.log").read_text()
    address = json.loads(sched_file.read_text())["address"]
    assert address.startswith("tcp://127.0.0.1:")
    start("worker", "--scheduler-file", str(sched_file), "--nworkers", "2", "--nthreads", "1", "--host", "127.0.0.1",
          "--no-dashboard", "--death-timeout", "60", log="worker.log")
    try:
        yield address
    finally:
        for p, fh in reversed(procs):
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGTERM)
                try:
                    p.wait(20)
                except subprocess.TimeoutExpired:
                    os.killpg(p.pid, signal.SIGKILL)
                    p.wait()
            fh.close()


def test_killed_sweep_on_a_cluster_resumes_with_the_local_result(tmp_path, ranges, cluster, local_results):
    out = tmp_path / "dask"
    cmd = [PY, str(REPO_ROOT / "scripts" / "sweep.py"), "--n", str(N), "--seed", str(SEED), "--ranges", str(ranges),
           "--out", str(out), "--scheduler", cluster]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=str(REPO_ROOT),
                         start_new_session=True)
    log = out / LOG_NAME
    try:
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline and p.poll() is None:
            if log.exists() and len(read_log(log)[1]) >= 2:
                break
            time.sleep(0.05)
        assert p.poll() is None, f"the sweep ended before it could be killed: {p.communicate()}"
        os.killpg(p.pid, signal.SIGKILL)
        p.wait()
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
    done = len(read_log(log)[1])
    assert 2 <= done < N
    r = _sweep(out, ranges, "--scheduler", cluster, "--resume")
    assert r.returncode in (0, 1), r.stderr
    assert f"resuming: {done} of {N} scenarios already in" in r.stderr
    assert "dask scheduler tcp://127.0.0.1:" in r.stdout
    assert "|" in r.stderr and f"{N}/{N}" in r.stderr                      # the progress bar reached the end
    assert _results(out) == local_results
    assert [x["index"] for x in read_log(log)[1]] == list(range(N))      # each scenario once in the log


def test_local_cluster_gives_the_local_result(tmp_path, ranges, local_results):
    out = tmp_path / "lc"
    r = _sweep(out, ranges, "--dask", "--workers", "2")
    assert r.returncode in (0, 1), r.stderr
    assert "dask LocalCluster worker(s)" in r.stdout
    assert _results(out) == local_results


def test_workers_without_ehm_are_a_clear_error(tmp_path, ranges, cluster, monkeypatch):
    """A scheduler whose workers cannot import ehm: the sweep says so instead of failing every scenario."""
    # the probe the sweep sends first, replaced by one that fails the way a worker without ehm does
    from distributed import Client

    from ehm.sim import sweep_exec

    with Client(cluster, timeout=30) as c:
        def broken_probe():
            raise ImportError("No module named 'ehm'")

        monkeypatch.setattr(sweep_exec, "_probe_worker", broken_probe)
        with pytest.raises(RuntimeError, match="cannot import ehm"):
            list(sweep_exec.iter_results(SEED, [0], backend="dask", scheduler=cluster))
        assert c.submit(sum, [1, 2], pure=False).result(timeout=60) == 3   # the cluster is still usable
