"""Test-session set-up shared by all tests.

Each pytest process (and each xdist worker) gets its own ROS_DOMAIN_ID *before* rclpy is imported
anywhere, so parallel workers, parallel test runs and leftover processes never exchange messages.
(ROS_LOCALHOST_ONLY / LOCALHOST discovery alone do not isolate processes of one host: ROS_WHEELS.md.)
"""

from __future__ import annotations

import os
import zlib

# Domain ids 0..232 are usable with Fast DDS; keep 0..9 and the interactive default 42 free.
_DOMAIN_BASE, _DOMAIN_SPAN = 100, 120


def _pick_domain_id() -> int:
    worker = os.environ.get("PYTEST_XDIST_WORKER", "gw0")
    index = int(worker[2:]) if worker.startswith("gw") and worker[2:].isdigit() else 0
    run_uid = os.environ.get("PYTEST_XDIST_TESTRUNUID") or f"{os.getpid()}"
    return _DOMAIN_BASE + (zlib.crc32(run_uid.encode()) + index) % _DOMAIN_SPAN


if "EHM_TEST_DOMAIN_FIXED" not in os.environ:
    os.environ["ROS_DOMAIN_ID"] = str(_pick_domain_id())
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
os.environ.setdefault("MPLBACKEND", "Agg")

# Hypothesis: a fixed example sequence by default (the README's test command and CI give the same verdict
# on every run: a random draw that lands in a known, xfail-documented defect region must not fail one run in
# ten); EHM_HYPOTHESIS=explore draws new examples (what finds such regions; a failure prints its blob).
# Either way every property test keeps its own example budget.
from hypothesis import settings as _hyp_settings  # noqa: E402

_hyp_settings.register_profile("fixed", derandomize=True, print_blob=True)
_hyp_settings.register_profile("explore", print_blob=True)
_HYP = os.environ.get("EHM_HYPOTHESIS", "fixed")
if _HYP not in ("fixed", "explore"):
    raise RuntimeError(f"EHM_HYPOTHESIS must be 'fixed' or 'explore', got {_HYP!r}")
_hyp_settings.load_profile(_HYP)
