#!/usr/bin/env bash
# make demo: filled in by the simulator / ROS runtime work.
set -euo pipefail
echo "make demo: the closed-loop BARN demo is not built yet" >&2
exit 1
