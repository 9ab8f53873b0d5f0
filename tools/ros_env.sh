#!/usr/bin/env bash
# The ROS 2 environment of every process this project starts (Makefile, tests,
# CI, the README's commands). The one place that decides it.
#
#   source tools/ros_env.sh        (bash) exports the variables below
#   tools/ros_env.sh --print       prints them as NAME=VALUE lines (for the
#                                  Makefile and test/conftest.py)
#
# Loopback only, sockets included:
#   ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT and
#   FASTRTPS_DEFAULT_PROFILES_FILE=config/dds/fastdds_loopback.xml, always the
#   two together. LOCALHOST alone keeps the traffic on 127.0.0.1 but leaves
#   every UDP socket bound to 0.0.0.0 or an interface address (rmw_fastrtps
#   replaces a profile's transports by its own); SYSTEM_DEFAULT without the
#   profile discovers by multicast on every interface. So if the profile is
#   missing, or the RMW is not Fast DDS (which is what reads the profile), this
#   refuses (exit/return 1) instead of falling back to either half.
#   ROS_STATIC_PEERS would add unicast peers on other hosts and
#   ROS_LOCALHOST_ONLY (deprecated) would override the range: both are cleared.
# Logs: ROS_LOG_DIR, the user's if set, else out/ros_log of this checkout
#   (never ~/.ros/log). The tests set a temporary one.
# ROS_DOMAIN_ID is left to the caller (Makefile default 77, a claimed free one
#   in the tests, your own for ad-hoc runs).

_hems_ros_env() {
    local root profile rmw log_dir
    root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd) || return 1
    profile="$root/config/dds/fastdds_loopback.xml"
    rmw=${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}
    log_dir=${ROS_LOG_DIR:-$root/out/ros_log}
    if [ ! -r "$profile" ]; then
        echo "tools/ros_env.sh: Fast DDS loopback profile $profile missing or unreadable;" \
             "refusing to start ROS 2 processes that would listen on every interface" >&2
        return 1
    fi
    case $rmw in
        rmw_fastrtps_cpp | rmw_fastrtps_dynamic_cpp) ;;
        *)
            echo "tools/ros_env.sh: RMW_IMPLEMENTATION=$rmw does not read the Fast DDS profile" \
                 "$profile; only rmw_fastrtps_cpp / rmw_fastrtps_dynamic_cpp keep every socket on loopback" >&2
            return 1 ;;
    esac
    printf '%s\n' \
        "ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT" \
        "FASTRTPS_DEFAULT_PROFILES_FILE=$profile" \
        "ROS_STATIC_PEERS=" \
        "ROS_LOCALHOST_ONLY=" \
        "RMW_IMPLEMENTATION=$rmw" \
        "ROS_LOG_DIR=$log_dir"
}

if [ "${BASH_SOURCE[0]}" != "$0" ]; then
    # sourced: export into the caller's shell, or leave it untouched on refusal
    if _hems_ros_env_lines=$(_hems_ros_env); then
        while IFS= read -r _hems_line; do
            export "${_hems_line?}"
        done <<< "$_hems_ros_env_lines"
        unset _hems_line _hems_ros_env_lines
        unset -f _hems_ros_env
    else
        unset _hems_ros_env_lines
        unset -f _hems_ros_env
        return 1
    fi
else
    case ${1:-} in
        --print) _hems_ros_env ;;
        *) echo "usage: source tools/ros_env.sh   |   tools/ros_env.sh --print" >&2; exit 2 ;;
    esac
fi
