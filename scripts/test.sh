#!/usr/bin/env bash
# Set-up (idempotent) + the whole default test suite. Extra arguments go to pytest,
# e.g. scripts/test.sh -k planner, or EHM_TEST_MARKERS=slow scripts/test.sh for the long sweeps.
set -euo pipefail
case "${1:-}" in -h|--help)
  cat <<'USAGE'
usage: scripts/test.sh [pytest arguments]

Set-up if needed (scripts/setup.sh), then the test suite in two phases: the tests that do not depend on
the wall clock on EHM_TEST_WORKERS xdist workers (default 2, each with its own ROS_DOMAIN_ID), then the
tests marked `timing` one at a time (no other worker beside them). Arguments go to pytest, e.g.
  scripts/test.sh tests/unit/test_bag.py        one file
  scripts/test.sh -k planner -n 0               by name, in one process
Environment: EHM_TEST_MARKERS (default "not slow"; "slow" runs the long sweeps), EHM_TEST_WORKERS.
pytest's own options: source scripts/env.sh; python -m pytest --help
USAGE
  exit 0;;
esac
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$ROOT/scripts/setup.sh"
# shellcheck source=/dev/null
source "$ROOT/scripts/env.sh"
cd "$ROOT"
# Two phases. 1: everything that does not depend on the wall clock, in parallel over the cores
# (pytest-xdist; each worker gets its own ROS_DOMAIN_ID, tests/conftest.py). 2: the tests marked `timing`
# (real-time graphs, wall-clock latencies, replay rates), one at a time, so no other worker's load decides
# their timing. A `-m` among the arguments selects the tests itself: then one phase runs what it selects.
markers="${EHM_TEST_MARKERS:-not slow}"
user_m=0
for a in "$@"; do case "$a" in -m|-m*) user_m=1;; esac; done
run_phase() {  # run_phase LABEL PYTEST-ARGS...; sets rc
  echo "[test] phase: $1" >&2; shift
  set +e; python -m pytest -p no:cacheprovider "$@"; rc=$?; set -e
}
if [ "$user_m" -eq 1 ]; then
  run_phase "selected by -m" -n "${EHM_TEST_WORKERS:-2}" "$@"
  if [ "$rc" -eq 5 ]; then echo "[test] error: no tests were collected" >&2; exit 1; fi
  exit "$rc"
fi
run_phase "parallel (not timing)" -n "${EHM_TEST_WORKERS:-2}" -m "($markers) and not timing" "$@"
rc1=$rc
run_phase "serial (timing)" -n 0 -m "($markers) and timing" "$@"
rc2=$rc
if [ "$rc1" -eq 5 ] && [ "$rc2" -eq 5 ]; then echo "[test] error: no tests were collected" >&2; exit 1; fi
[ "$rc1" -eq 5 ] && rc1=0
[ "$rc2" -eq 5 ] && rc2=0
if [ "$rc1" -ne 0 ]; then echo "[test] parallel phase failed (exit $rc1)" >&2; exit "$rc1"; fi
if [ "$rc2" -ne 0 ]; then echo "[test] serial timing phase failed (exit $rc2)" >&2; exit "$rc2"; fi
exit 0
