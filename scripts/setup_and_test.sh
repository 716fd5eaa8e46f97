#!/usr/bin/env bash
# One command: set up .venv (ROS 2 Jazzy from PyPI wheels + this package) and run
# every check: flake8 (99 columns, pep257 via flake8-docstrings, as ament_flake8 and
# ament_pep257 would), mypy on the core, and the whole pytest suite (pytest-timeout
# on every test). Every stage runs; the exit status is non-zero if any failed.
# Extra arguments go to pytest.
set -euo pipefail
. "$(dirname "$0")/ros_env.sh"
cd "$REPO"
ensure_venv test
export PATH=$VENV/bin:$PATH

failed=()
echo '== flake8'
flake8 trailer_planner_ros test bench scripts setup.py || failed+=(flake8)
echo '== mypy trailer_planner_ros/core'
mypy trailer_planner_ros/core || failed+=(mypy)
echo '== pytest'
python -m pytest -p no:cacheprovider --timeout=600 -ra test/ "$@" || failed+=(pytest)
if [ ${#failed[@]} -gt 0 ]; then
    echo "FAILED stages: ${failed[*]}"
    exit 1
fi
echo 'all stages passed'
