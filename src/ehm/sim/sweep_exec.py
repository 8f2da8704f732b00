"""Where the property sweep's scenarios run and where their results go (issue 19, item 3).

Backends (:func:`iter_results`), all yielding :func:`ehm.sim.sweep.run_one` results in completion order:

- ``"local"``: a ``multiprocessing`` pool of ``workers`` processes on this machine (1: in this process);
- ``"dask"``: a ``dask.distributed`` cluster — an existing scheduler (``scheduler="tcp://host:port"``;
  its workers must be able to import ``ehm``, checked before anything is submitted) or, with
  ``scheduler="local"``, a ``LocalCluster`` of ``workers`` single-threaded worker processes on loopback.

Every scenario is a pure function of ``(seed, index, ranges)``, so each backend gives the same results
(only ``wall_time`` differs).

:class:`ResultLog` writes the results as they come, one JSON line each after a header line that names
the sweep (seed, ranges); a sweep that was killed resumes from it: the indices it holds are not run
again (a last line cut by the kill is dropped). The final result (results sorted by index) is the same
as that of an uninterrupted run.

No ROS import anywhere.
"""

from __future__ import annotations

import dataclasses
import json
import multiprocessing as mp
import os
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator, Mapping, Optional, Sequence

from ehm.sim.sweep import SweepRanges, run_one

#: Format version of the result log's header line.
LOG_VERSION = 1
#: Name of the result log inside a sweep's output directory.
LOG_NAME = "results.jsonl"
#: Seconds to wait for an existing scheduler to answer (dask's connect timeout).
CONNECT_TIMEOUT = 10.0
#: Fields of a result that depend on the machine and the moment, not on the scenario.
TIMING_FIELDS = ("wall_time",)


class SweepLogError(ValueError):
    """A result log that does not belong to this sweep, or is not a result log."""


def ranges_mapping(ranges: SweepRanges) -> dict:
    """The ranges as JSON-able data (tuples become lists), as the log's header stores them."""
    return json.loads(json.dumps(dataclasses.asdict(ranges)))


def comparable(result: Mapping[str, Any]) -> dict:
    """A result without its timing fields, through a JSON round trip (what two runs must agree on)."""
    return json.loads(json.dumps({k: v for k, v in result.items() if k not in TIMING_FIELDS}, default=str))


class ResultLog:
    """A sweep's results as JSON lines: ``{"ehm_sweep": 1, "seed": …, "ranges": {…}}``, then one result a line.

    Parameters
    ----------
    path : path
        The log file (created with its directory).
    seed : int
    ranges : SweepRanges
    resume : bool
        True: keep the results already in the file (it must belong to the same seed and ranges), a line
        cut short by a kill is dropped; False: start a new file.

    Raises
    ------
    SweepLogError
        ``resume`` and the file is not a result log or belongs to another seed or other ranges.
    """

    def __init__(self, path, seed: int, ranges: SweepRanges, resume: bool = False):
        self.path = Path(path)
        self.header = {"ehm_sweep": LOG_VERSION, "seed": int(seed), "ranges": ranges_mapping(ranges)}
        self.done: dict[int, dict] = {}
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if resume and self.path.exists() and b"\n" in self.path.read_bytes()[:1 << 20]:   # a complete header
            self._load()
            self._fh = open(self.path, "a", encoding="utf-8")  # noqa: SIM115 - closed in close()
        else:
            self._fh = open(self.path, "w", encoding="utf-8")  # noqa: SIM115
            self._write(self.header)

    def _load(self) -> None:
        raw = self.path.read_bytes()
        lines = raw.split(b"\n")
        try:
            head = json.loads(lines[0])
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise SweepLogError(f"{self.path} is not a sweep result log (first line: {exc})") from None
        if not isinstance(head, dict) or head.get("ehm_sweep") != LOG_VERSION:
            raise SweepLogError(f"{self.path} is not a sweep result log of version {LOG_VERSION}")
        for key in ("seed", "ranges"):
            if head.get(key) != self.header[key]:
                raise SweepLogError(f"{self.path} belongs to another sweep: its {key} is {head.get(key)!r}, this "
                                    f"sweep's is {self.header[key]!r} (use another --out or drop --resume)")
        # lines[1:-1] ended with a newline; lines[-1] did not (empty, or cut by a kill: dropped)
        good = len(lines[0]) + 1
        for line in lines[1:-1]:
            if line.strip():
                try:
                    res = json.loads(line)
                except (json.JSONDecodeError, UnicodeDecodeError):
                    break   # a damaged line: it and everything after it are run again
                self.done[int(res["index"])] = res
            good += len(line) + 1
        if good < len(raw):
            with open(self.path, "r+b") as fh:
                fh.truncate(good)

    def _write(self, obj) -> None:
        self._fh.write(json.dumps(obj, default=str) + "\n")
        self._fh.flush()

    def append(self, result: Mapping[str, Any]) -> None:
        """Write one result (flushed at once: a kill loses nothing that was appended)."""
        self._write(result)
        self.done[int(result["index"])] = dict(result)

    def close(self) -> None:
        if not self._fh.closed:
            self._fh.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def read_log(path) -> tuple[dict, list[dict]]:
    """(header, results sorted by index) of a result log (a last line without its newline is ignored)."""
    lines = Path(path).read_text(encoding="utf-8").split("\n")
    head = json.loads(lines[0])
    out = {}
    for line in lines[1:-1]:
        if line.strip():
            r = json.loads(line)
            out[int(r["index"])] = r
    return head, [out[i] for i in sorted(out)]


# ------------------------------------------------------------------------------------------- backends

def _run_one_star(args) -> dict:
    return run_one(*args)


class LocalBackend:
    """A ``multiprocessing`` pool of ``workers`` processes (1: this process), kept open between calls of
    :meth:`results` (a context manager)."""

    def __init__(self, workers: int = 1, start_method: str = "spawn"):
        self.workers = int(workers)
        self._pool = mp.get_context(start_method).Pool(self.workers) if self.workers > 1 else None

    def results(self, seed: int, indices: Sequence[int], ranges: SweepRanges) -> Iterator[dict]:
        tasks = [(int(seed), int(i), ranges) for i in indices]
        if self._pool is None:
            return map(_run_one_star, tasks)
        return self._pool.imap_unordered(_run_one_star, tasks, chunksize=1)

    def warm(self, seed: int, index: int, ranges: SweepRanges) -> None:
        """Run scenario ``index`` once in every worker (imports, numba caches) and drop the results."""
        if self._pool is None:
            run_one(seed, index, ranges)
        else:
            self._pool.map(_run_one_star, [(int(seed), int(index), ranges)] * self.workers, chunksize=1)

    def close(self) -> None:
        if self._pool is not None:
            self._pool.terminate()
            self._pool.join()
            self._pool = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _probe_worker() -> str:
    """Runs on a dask worker: where its ehm comes from (raises ImportError if it has none)."""
    import ehm
    import ehm.sim.sweep  # noqa: F401

    return os.path.dirname(ehm.__file__)


class DaskBackend:
    """A ``dask.distributed`` client of the scheduler at ``scheduler`` or, for ``"local"``, of a LocalCluster
    of ``workers`` single-threaded worker processes on loopback (a context manager).

    Raises
    ------
    ConnectionError
        The scheduler cannot be reached, or has no worker, within :data:`CONNECT_TIMEOUT`.
    RuntimeError
        Its workers cannot import ehm.
    """

    def __init__(self, scheduler: str = "local", workers: int = 1):
        try:
            from distributed import Client, LocalCluster
        except ImportError as exc:   # pragma: no cover - setup.sh installs it
            raise RuntimeError(f"the dask backend needs dask.distributed (scripts/setup.sh installs it): {exc}") \
                from None
        self.cluster = self.client = None
        try:
            if scheduler == "local":
                self.cluster = LocalCluster(n_workers=int(workers), threads_per_worker=1, processes=True,
                                            host="127.0.0.1", dashboard_address="127.0.0.1:0",
                                            worker_dashboard_address=None)   # its HTTP server on loopback
            try:
                self.client = Client(self.cluster if self.cluster is not None else scheduler, timeout=CONNECT_TIMEOUT)
            except OSError as exc:
                raise ConnectionError(f"cannot reach the dask scheduler at {scheduler!r}: {exc}") from None
            try:
                self.client.wait_for_workers(1, timeout=CONNECT_TIMEOUT)
            except TimeoutError:
                raise ConnectionError(f"the dask scheduler at {scheduler!r} has no worker") from None
            try:
                self.client.submit(_probe_worker, pure=False).result(timeout=60)
            except ImportError as exc:
                raise RuntimeError(f"the dask workers cannot import ehm ({exc}): install it in the workers' "
                                   f"environment (pip install -e <repository>)") from None
        except BaseException:
            self.close()
            raise

    def results(self, seed: int, indices: Sequence[int], ranges: SweepRanges) -> Iterator[dict]:
        from distributed import as_completed

        futures = self.client.map(run_one, [int(seed)] * len(indices), [int(i) for i in indices],
                                  ranges=ranges, pure=False)
        try:
            for fut in as_completed(futures):
                yield fut.result()
        finally:
            self.client.cancel(futures)

    def warm(self, seed: int, index: int, ranges: SweepRanges) -> None:
        """Run scenario ``index`` once on every worker (imports, numba caches) and drop the results."""
        self.client.run(run_one, int(seed), int(index), ranges)

    def close(self) -> None:
        if self.client is not None:
            self.client.close()
            self.client = None
        if self.cluster is not None:
            self.cluster.close()
            self.cluster = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def open_backend(backend: str = "local", workers: int = 1, scheduler: str = "local"):
    """A :class:`LocalBackend` or :class:`DaskBackend` (arguments as :func:`iter_results`)."""
    if int(workers) < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    if backend == "local":
        return LocalBackend(int(workers))
    if backend == "dask":
        if scheduler != "local" and "://" not in scheduler and ":" not in scheduler:
            raise ValueError(f"scheduler must be 'local' or an address like tcp://127.0.0.1:8786, got {scheduler!r}")
        return DaskBackend(scheduler, int(workers))
    raise ValueError(f"backend must be 'local' or 'dask', got {backend!r}")


def _iter(seed: int, idx: list[int], r: SweepRanges, backend: str, workers: int, scheduler: str) -> Iterator[dict]:
    with open_backend(backend, workers, scheduler) as be:
        yield from be.results(seed, idx, r)


def iter_results(seed: int, indices: Iterable[int], ranges: Optional[SweepRanges] = None, backend: str = "local",
                 workers: int = 1, scheduler: str = "local") -> Iterator[dict]:
    """:func:`run_one` results of the scenarios ``indices`` of sweep ``seed``, in completion order.

    Parameters
    ----------
    backend : {"local", "dask"}
    workers : int
        Local worker processes (``"local"``, or a dask ``LocalCluster``); ignored for an existing scheduler.
    scheduler : str
        ``"local"`` (a LocalCluster on loopback) or a scheduler address ``tcp://host:port``.

    Raises
    ------
    ValueError
        Unknown backend, workers < 1, a bad scheduler address, negative seed or index.
    ConnectionError
        The scheduler cannot be reached within :data:`CONNECT_TIMEOUT`.
    RuntimeError
        The dask workers cannot import ehm.
    """
    r = ranges or SweepRanges()
    r.validate()
    idx = [int(i) for i in indices]
    if int(seed) < 0 or any(i < 0 for i in idx):
        raise ValueError(f"seed and indices must be >= 0, got seed {seed}")
    if int(workers) < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    if not idx:
        return iter(())
    if backend not in ("local", "dask"):
        raise ValueError(f"backend must be 'local' or 'dask', got {backend!r}")
    if backend == "dask" and scheduler != "local" and "://" not in scheduler and ":" not in scheduler:
        raise ValueError(f"scheduler must be 'local' or an address like tcp://127.0.0.1:8786, got {scheduler!r}")
    return _iter(int(seed), idx, r, backend, int(workers), scheduler)


def run_logged(n: int, seed: int, ranges: Optional[SweepRanges] = None, log_path=None, resume: bool = False,
               start: int = 0, progress: Optional[Callable[[int, int, dict], None]] = None,
               **backend) -> tuple[list[dict], int]:
    """Run scenarios ``start .. start+n-1`` of sweep ``seed`` with a result log; returns (results sorted by
    index, how many came from the log). ``backend``: the keywords of :func:`iter_results`.

    With ``resume`` the scenarios already in the log are not run again; ``progress(done, total, result)``
    is called for each new result (``done`` counts the resumed ones too).
    """
    if int(n) < 1 or int(start) < 0:
        raise ValueError(f"n must be >= 1 and start >= 0, got {n}, {start}")
    r = ranges or SweepRanges()
    wanted = range(int(start), int(start) + int(n))
    if log_path is None:
        results = {}
        for res in iter_results(seed, wanted, r, **backend):
            results[res["index"]] = res
            if progress is not None:
                progress(len(results), len(wanted), res)
        return [results[i] for i in wanted], 0
    with ResultLog(log_path, seed, r, resume=resume) as log:
        have = {i: log.done[i] for i in wanted if i in log.done}
        resumed = len(have)
        todo = [i for i in wanted if i not in have]
        for res in iter_results(seed, todo, r, **backend):
            log.append(res)
            have[res["index"]] = res
            if progress is not None:
                progress(len(have), len(wanted), res)
    return [have[i] for i in wanted], resumed
