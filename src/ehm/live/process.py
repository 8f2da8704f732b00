"""The live view's bridge as a child process of a run (``scripts/run.py --live PORT``); no ROS import here.

:class:`LiveProcess` starts ``python -m ehm.live`` with the graph's environment (its ROS domain; the bridge
exits if the runner disappears, like the nodes), waits until its WebSocket server listens and reads the
port from its first log lines, and stops it with SIGINT (SIGKILL after a grace period).
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import threading
import time
from typing import Optional

#: The bridge's log line that names its server (ehm.live.bridge.LiveBridge).
_LISTENING = re.compile(r"Foxglove WebSocket server on ws://([^:\s]+):(\d+)")
#: Seconds to wait for the server to listen (the bridge imports rclpy and the SDK first).
START_TIMEOUT = 60.0
#: Seconds between SIGINT and SIGKILL at stop.
STOP_GRACE = 5.0


class LiveProcess:
    """A running bridge. ``port``: the server's TCP port; ``url``: ws://host:port; ``lines``: its log."""

    def __init__(self, port: int, scenario: Optional[str] = None, domain_id: Optional[int] = None,
                 host: Optional[str] = None, echo=sys.stderr, timeout: float = START_TIMEOUT,
                 namespace: Optional[str] = None):
        from ehm.config import REPO_ROOT
        from ehm.runner import node_env, python_executable

        cmd = [python_executable(), "-m", "ehm.live", "--port", str(int(port))]
        if scenario is not None:
            cmd += ["--scenario", str(scenario)]
        if domain_id is not None:
            cmd += ["--domain-id", str(int(domain_id))]
        if host is not None:
            cmd += ["--host", host]
        if namespace is not None:
            cmd += ["--namespace", namespace]
        self.lines: list[str] = []
        self._echo = echo
        self._ready = threading.Event()
        self.port: Optional[int] = None
        self.url: Optional[str] = None
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=node_env(domain_id),
                                     cwd=str(REPO_ROOT), start_new_session=True, text=True, bufsize=1)
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        deadline = time.monotonic() + timeout
        while not self._ready.wait(0.05):
            if self.proc.poll() is not None or time.monotonic() > deadline:
                self.stop()
                tail = "\n".join(self.lines[-10:])
                raise RuntimeError(f"the live view did not start (exit code {self.proc.returncode}):\n{tail}")

    def _read(self) -> None:
        for line in self.proc.stdout:
            line = line.rstrip("\n")
            self.lines.append(line)
            m = _LISTENING.search(line)
            if m and not self._ready.is_set():
                self.port = int(m.group(2))
                self.url = f"ws://{m.group(1)}:{self.port}"
                self._ready.set()
            if self._echo is not None and ("error" in line.lower() or m or "live view closed" in line):
                print(f"[live] {line}", file=self._echo, flush=True)

    def alive(self) -> bool:
        return self.proc.poll() is None

    def stop(self, grace: float = STOP_GRACE) -> Optional[int]:
        """Stop the bridge; returns its exit code."""
        if self.proc.poll() is None:
            try:
                os.killpg(self.proc.pid, signal.SIGINT)
            except ProcessLookupError:
                pass
            try:
                self.proc.wait(grace)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait()
        self._reader.join(1.0)
        return self.proc.returncode

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop()
