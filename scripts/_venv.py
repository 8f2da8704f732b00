"""Make every script run with the workspace's .venv, whatever `python3` the shell finds.

Imported first by the scripts in this directory: it applies the safe ROS defaults of scripts/env.sh
where unset (domain 42, discovery on this host), and if the interpreter is not the repository's
.venv/bin/python (and that exists), re-executes the script with it, so `scripts/run.py …` works without
`source scripts/env.sh`. If the venv is missing, it says how to create it.

In the venv's interpreter it also makes every script stoppable and inspectable the same way: SIGINT raises
KeyboardInterrupt however the script was started (a command put in the background by a non-interactive
shell, `cmd &` in a script as a CI job may run the suite, inherits SIGINT *ignored* — POSIX — and Python
keeps it so: a `kill -INT`, what the tests and supervisors send for a Ctrl-C, did nothing and a run went on
to its end), and `kill -USR1 <pid>` prints every thread's stack to stderr (a script that does not end:
where it waits).
"""

from __future__ import annotations

import os
import signal
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
VENV_PYTHON = ROOT / ".venv" / "bin" / "python"


#: The same safe ROS defaults as scripts/env.sh (kept only where the shell has not set them).
ROS_DEFAULTS = {"ROS_DOMAIN_ID": "42", "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
                "RMW_IMPLEMENTATION": "rmw_fastrtps_cpp"}


def signals() -> None:
    """SIGINT → KeyboardInterrupt (also when inherited ignored); SIGUSR1 → every thread's stack on stderr."""
    signal.signal(signal.SIGINT, signal.default_int_handler)
    from ehm.stacks import dump_stacks_on_signal

    dump_stacks_on_signal()


def ensure() -> None:
    for k, v in ROS_DEFAULTS.items():
        os.environ.setdefault(k, v)
    if Path(sys.prefix).resolve() == (ROOT / ".venv").resolve():
        signals()
        return
    if not VENV_PYTHON.exists():
        sys.stderr.write(f"ehm: no virtual environment yet; run {ROOT / 'scripts' / 'setup.sh'} first\n")
        raise SystemExit(2)
    env = dict(os.environ)
    env.pop("_ROS_WHEELS_BOOTSTRAP_COMPLETE", None)   # let the venv's ROS bootstrap run (ROS_WHEELS.md)
    os.execve(str(VENV_PYTHON), [str(VENV_PYTHON), *sys.argv], env)


ensure()
