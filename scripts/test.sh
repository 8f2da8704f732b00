#!/usr/bin/env bash
# Set-up (idempotent) + the whole default test suite. Extra arguments go to pytest,
# e.g. scripts/test.sh -k planner, or scripts/test.sh -m slow for the long sweeps.
set -euo pipefail
case "${1:-}" in -h|--help)
  cat <<'USAGE'
usage: scripts/test.sh [pytest arguments]

Set-up if needed (scripts/setup.sh), then the test suite with pytest on EHM_TEST_WORKERS xdist workers
(default 2), each with its own ROS_DOMAIN_ID. Arguments go to pytest, e.g.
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
# Parallel over the cores (pytest-xdist); each worker gets its own ROS_DOMAIN_ID (tests/conftest.py).
set +e
python -m pytest -p no:cacheprovider -n "${EHM_TEST_WORKERS:-2}" -m "${EHM_TEST_MARKERS:-not slow}" "$@"
rc=$?
set -e
if [ "$rc" -eq 5 ]; then echo "[test] error: no tests were collected" >&2; exit 1; fi
exit "$rc"
