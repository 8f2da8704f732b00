"""The sweep's result log and backends (issue 19, item 3), without a cluster: the log's resume rules, and
the local backend gives run_one's results."""

from __future__ import annotations

import json

import pytest

from ehm.sim.sweep import SweepRanges, run_one
from ehm.sim.sweep_exec import (LOG_NAME, ResultLog, SweepLogError, comparable, iter_results, read_log,
                                run_logged)

FAST = SweepRanges(duration=(1.0, 1.5))


def _fake(i: int) -> dict:
    return {"seed": 3, "index": i, "kind": "cylinder/arc", "ok": True, "rms_error_max": 1e-4 * i, "wall_time": 0.1}


def test_log_resumes_what_it_holds_and_drops_a_line_cut_by_a_kill(tmp_path):
    path = tmp_path / LOG_NAME
    with ResultLog(path, 3, FAST) as log:
        for i in (4, 0, 2):
            log.append(_fake(i))
    with open(path, "a") as fh:
        fh.write('{"seed": 3, "index": 7, "kind": "cyl')          # the write a kill interrupted
    log = ResultLog(path, 3, FAST, resume=True)
    assert sorted(log.done) == [0, 2, 4]
    log.append(_fake(7))
    log.close()
    head, results = read_log(path)
    assert head["seed"] == 3 and [r["index"] for r in results] == [0, 2, 4, 7]
    assert all(json.loads(line) for line in path.read_text().splitlines())   # the cut line is gone


def test_log_without_resume_starts_over(tmp_path):
    path = tmp_path / LOG_NAME
    with ResultLog(path, 3, FAST) as log:
        log.append(_fake(1))
    assert ResultLog(path, 3, FAST, resume=False).done == {}
    assert read_log(path)[1] == []


@pytest.mark.parametrize("seed, ranges, match", [(4, FAST, "seed"), (3, SweepRanges(), "ranges")])
def test_log_of_another_sweep_is_refused(tmp_path, seed, ranges, match):
    path = tmp_path / LOG_NAME
    with ResultLog(path, 3, FAST) as log:
        log.append(_fake(1))
    with pytest.raises(SweepLogError, match=f"another sweep: its {match}"):
        ResultLog(path, seed, ranges, resume=True)


def test_a_file_that_is_no_log_is_refused(tmp_path):
    path = tmp_path / "x.jsonl"
    path.write_text("hello\n")
    with pytest.raises(SweepLogError, match="not a sweep result log"):
        ResultLog(path, 0, FAST, resume=True)


def test_bad_backend_arguments_are_clear_errors():
    with pytest.raises(ValueError, match="backend"):
        iter_results(0, [0], FAST, backend="spark")
    with pytest.raises(ValueError, match="workers"):
        iter_results(0, [0], FAST, workers=0)
    with pytest.raises(ValueError, match="scheduler"):
        iter_results(0, [0], FAST, backend="dask", scheduler="nowhere")
    with pytest.raises(ValueError, match=">= 0"):
        iter_results(-1, [0], FAST)


def test_unreachable_scheduler_is_a_connection_error():
    import socket

    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()   # nothing listens there now
    with pytest.raises(ConnectionError, match="cannot reach the dask scheduler"):
        list(iter_results(0, [0], FAST, backend="dask", scheduler=f"tcp://127.0.0.1:{port}"))


def test_local_backend_in_process_gives_run_ones_results(tmp_path):
    results, resumed = run_logged(2, 11, FAST, log_path=tmp_path / LOG_NAME, workers=1)
    assert resumed == 0 and [r["index"] for r in results] == [0, 1]
    assert [comparable(r) for r in results] == [comparable(run_one(11, i, FAST)) for i in (0, 1)]
    # resuming a complete log runs nothing and gives the same results
    again, resumed = run_logged(2, 11, FAST, log_path=tmp_path / LOG_NAME, resume=True, workers=1)
    assert resumed == 2 and [comparable(r) for r in again] == [comparable(r) for r in results]
