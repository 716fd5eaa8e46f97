#!/usr/bin/env bash
# One command: set up .venv and run the ROS demo: trailer_simulator and
# trailer_planner as separate processes over DDS on loopback, the paper's Figure 1
# maneuver requested through ~/plan (max_speed 1 m/s, max_yaw_rate 1 rad/s, L = 1 m);
# prints the final configuration error and the singular crossings and writes the
# figure (docs/ros_demo_figure1.png unless --output is given).
set -euo pipefail
. "$(dirname "$0")/ros_env.sh"
cd "$REPO"
ensure_venv plot
"$VENV/bin/python" scripts/demo.py "$@"
