#!/usr/bin/env bash
# Source me (bash/zsh): `source scripts/env.sh` — activates the ehm workspace in this shell.
# Sets the venv, the ament/library/Python paths of the interface package (installed into the venv
# prefix by scripts/setup.sh) and safe ROS defaults: traffic on this host only and a domain id.
# Existing ROS_DOMAIN_ID / ROS_AUTOMATIC_DISCOVERY_RANGE values are kept.
case "${1:-}" in -h|--help)
  echo "usage: source scripts/env.sh"
  echo
  echo "Activates the ehm workspace in this shell: its .venv, the ament/library/Python paths of the"
  echo "ehm_msgs interface package, and safe ROS defaults (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST,"
  echo "ROS_DOMAIN_ID=42 unless set, the graph's Fast DDS profile). Run scripts/setup.sh first."
  return 0 2>/dev/null || exit 0;;
esac
_ehm_root="$(cd "$(dirname "${BASH_SOURCE[0]:-${(%):-%x}}")/.." && pwd)"
if [ ! -x "$_ehm_root/.venv/bin/python" ]; then
  echo "ehm: no .venv yet; run $_ehm_root/scripts/setup.sh first" >&2
  return 1 2>/dev/null || exit 1
fi
export VIRTUAL_ENV="$_ehm_root/.venv"
case ":$PATH:" in *":$VIRTUAL_ENV/bin:"*) ;; *) export PATH="$VIRTUAL_ENV/bin:$PATH" ;; esac
export AMENT_PREFIX_PATH="$VIRTUAL_ENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
export CMAKE_PREFIX_PATH="$VIRTUAL_ENV${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}"
case ":${LD_LIBRARY_PATH:-}:" in *":$VIRTUAL_ENV/lib:"*) ;; *) export LD_LIBRARY_PATH="$VIRTUAL_ENV/lib${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}" ;; esac
export RMW_IMPLEMENTATION="${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}"
# Keep DDS discovery on this host. (ROS_LOCALHOST_ONLY alone does not isolate processes of one host:
# use distinct ROS_DOMAIN_IDs for runs that must not see each other.)
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-42}"
# The graph's Fast DDS tuning (config/middleware/fastdds_profiles.xml) unless one is set already.
if [ -z "${FASTRTPS_DEFAULT_PROFILES_FILE:-}" ] && [ -z "${FASTDDS_DEFAULT_PROFILES_FILE:-}" ]; then
  export FASTRTPS_DEFAULT_PROFILES_FILE="$_ehm_root/config/middleware/fastdds_profiles.xml"
fi
export EHM_ROOT="$_ehm_root"
unset _ehm_root
