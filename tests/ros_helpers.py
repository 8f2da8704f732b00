"""Helpers for tests that spin real rclpy nodes in-process."""

from __future__ import annotations

import contextlib
import time
from typing import Callable, Iterator


@contextlib.contextmanager
def ros_context() -> Iterator[object]:
    """An isolated rclpy Context for one test (init on entry, shutdown on exit)."""
    import rclpy

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        yield ctx
    finally:
        with contextlib.suppress(Exception):
            rclpy.shutdown(context=ctx)


def spin_until(executor, predicate: Callable[[], bool], timeout: float = 10.0, step: float = 0.01) -> bool:
    """Spin ``executor`` until ``predicate()`` is true or ``timeout`` [s] of wall time passed."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        executor.spin_once(timeout_sec=step)
        if predicate():
            return True
    return predicate()


def communicate_or_explain(p, timeout: float, logs=None) -> str:
    """``p.communicate(timeout)`` of a ``scripts/run.py`` process (stdout piped, stderr into it); if it has not
    ended by then, fail the test with what explains it: the runner's stacks (run.py dumps them on SIGUSR1),
    the scheduling class, state and wait channel of every ehm process, and the tail of each log in ``logs``."""
    import signal
    import subprocess
    from pathlib import Path

    import pytest

    try:
        return p.communicate(timeout=timeout)[0].decode(errors="replace")
    except subprocess.TimeoutExpired:
        pass
    ps = subprocess.run(["ps", "-ww", "-eo", "pid,ppid,cls,rtprio,stat,pcpu,wchan:24,args"], capture_output=True,
                        text=True).stdout.splitlines()
    ps = "\n".join([ps[0]] + [ln for ln in ps[1:] if "ehm" in ln or "run.py" in ln])
    p.send_signal(signal.SIGUSR1)
    time.sleep(2.0)
    p.kill()
    out = p.communicate()[0].decode(errors="replace")
    tails = []
    for f in sorted(Path(logs).glob("*.log")) if logs else ():
        tails.append(f"--- {f.name}\n" + "\n".join(f.read_text(errors="replace").splitlines()[-15:]))
    pytest.fail(f"scripts/run.py did not end within {timeout} s\n--- processes\n{ps}\n--- run.py output "
                f"(stacks last)\n{out[-6000:]}\n" + "\n".join(tails))
