"""Where a process waits: ``kill -USR1 <pid>`` writes every thread's Python stack to the process's stderr
(its log), through :mod:`faulthandler`, which writes from the signal handler itself and so also reports a
process whose main thread is blocked in C code. Every process the stack starts registers it: the scripts
(``scripts/_venv.py``), the node processes (``ehm.nodes.process.run_node``), the lifecycle manager and the
simulated ECU; the runner sends the signal before it kills a process that hung (``GraphRun.dump_stacks``)."""

from __future__ import annotations

import faulthandler
import signal

#: The signal that asks a process for its stacks.
STACK_SIGNAL = signal.SIGUSR1


def dump_stacks_on_signal() -> None:
    """Register :data:`STACK_SIGNAL` → every thread's stack on stderr (the process then goes on)."""
    faulthandler.register(STACK_SIGNAL, all_threads=True)
