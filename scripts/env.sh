# shellcheck shell=bash
# Source this file (bash) to use panto's environment by hand:
#
#     ./scripts/setup_env        # once (creates .venv and builds ros2_ws)
#     source scripts/env.sh
#
# It activates the project virtualenv (.venv, which holds ROS 2 Jazzy from PyPI wheels) as the
# ROS underlay, sources the colcon workspace ros2_ws/install/setup.bash as the overlay, and
# sets ROS defaults: RMW_IMPLEMENTATION=rmw_fastrtps_cpp and
# ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, unless already set.  ROS_DOMAIN_ID is left alone.

_panto_env() {
    local repo venv sp d
    repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
    venv="$repo/.venv"
    if [ ! -x "$venv/bin/python" ] || [ ! -f "$repo/ros2_ws/install/setup.bash" ]; then
        echo "env.sh: environment not set up; run $repo/scripts/setup_env first" >&2
        return 1
    fi
    export PANTO_ROOT="$repo"

    # Virtualenv (deactivate any other one first).
    if [ -n "${VIRTUAL_ENV:-}" ] && [ "$VIRTUAL_ENV" != "$venv" ] \
       && declare -F deactivate >/dev/null; then
        deactivate
    fi
    if [ "${VIRTUAL_ENV:-}" != "$venv" ]; then
        # shellcheck disable=SC1091
        source "$venv/bin/activate"
    fi

    # The venv is the ROS underlay prefix.
    case ":${AMENT_PREFIX_PATH:-}:" in *":$venv:"*) ;;
        *) export AMENT_PREFIX_PATH="$venv${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}" ;; esac
    case ":${CMAKE_PREFIX_PATH:-}:" in *":$venv:"*) ;;
        *) export CMAKE_PREFIX_PATH="$venv${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}" ;; esac

    # Shared libraries of the ROS wheels.  The wheels' start-up hook (ros_wheels_bootstrapper)
    # would otherwise re-exec every Python process to set the same LD_LIBRARY_PATH.
    sp="$venv/lib/python3.11/site-packages"
    for d in "$venv/lib" "$sp"/ros_*.libs; do
        [ -d "$d" ] || continue
        case ":${LD_LIBRARY_PATH:-}:" in *":$d:"*) ;;
            *) export LD_LIBRARY_PATH="$d${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}" ;; esac
    done
    export _ROS_WHEELS_BOOTSTRAP_COMPLETE=1

    # Workspace overlay (colcon's scripts do not cope with `set -u`).
    local had_u=0
    case $- in *u*) had_u=1; set +u ;; esac
    # shellcheck disable=SC1091
    source "$repo/ros2_ws/install/setup.bash"
    [ "$had_u" = 1 ] && set -u

    export RMW_IMPLEMENTATION="${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}"
    export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
    return 0
}
_panto_env
_panto_env_rc=$?
unset -f _panto_env
if [ "$_panto_env_rc" != 0 ]; then
    unset _panto_env_rc
    return 1
fi
unset _panto_env_rc
