"""Make every script run with the workspace's .venv, whatever `python3` the shell finds.

Imported first by the scripts in this directory: if the interpreter is not the repository's
.venv/bin/python (and that exists), the script is re-executed with it, so `scripts/run.py …` works
without `source scripts/env.sh`. If the venv is missing, it says how to create it.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
VENV_PYTHON = ROOT / ".venv" / "bin" / "python"


def ensure() -> None:
    if Path(sys.prefix).resolve() == (ROOT / ".venv").resolve():
        return
    if not VENV_PYTHON.exists():
        sys.stderr.write(f"ehm: no virtual environment yet; run {ROOT / 'scripts' / 'setup.sh'} first\n")
        raise SystemExit(2)
    env = dict(os.environ)
    env.pop("_ROS_WHEELS_BOOTSTRAP_COMPLETE", None)   # let the venv's ROS bootstrap run (ROS_WHEELS.md)
    os.execve(str(VENV_PYTHON), [str(VENV_PYTHON), *sys.argv], env)


ensure()
