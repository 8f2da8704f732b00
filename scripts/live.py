#!/usr/bin/env python3
"""Live view of a running ehm graph in Foxglove: scripts/live.py [--port 8765] [--scenario FILE] [--domain-id N].

Serves the graph's topics, the tracking plots' values and the arm's 3D scene over the Foxglove WebSocket
protocol on 127.0.0.1 (ehm.live; layout: config/foxglove/ehm_live_layout.json). See --help.
"""

from __future__ import annotations

import _venv  # noqa: F401,E402  (re-executes with the workspace's .venv if needed)

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from ehm.live.cli import main  # noqa: E402

if __name__ == "__main__":
    sys.exit(main())
