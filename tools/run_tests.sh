#!/usr/bin/env bash
# `make test`: bootstrap, then pytest over tests/ and jaw_sim_pkg/test/ (pytest.ini) in the
# workspace environment, with DDS on loopback and a ROS domain of this run's own: pytest
# (tests/conftest.py, tests/ros_domain.py) locks /tmp/jaw_ros_domain_<N>.lock for a domain no
# other run holds and whose DDS port is free, for the whole run; JAW_TEST_ROS_DOMAIN_ID=N names
# the domain instead (locked too; refused while another run holds it).
# Arguments go to pytest. Exit code: pytest's; 5 (no test ran) is reported as a failure.
# With JAW_PYTEST_RC_FILE set, pytest's exit code is also written to that file (.ci/run uses it).
set -euo pipefail
ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$ROOT"

bash tools/bootstrap.sh

# Shared lock on the workspace while it is in use: a bootstrap in this tree waits for the end.
exec 9>"$ROOT/.bootstrap.lock"
flock -s -n 9 || { echo "run_tests: waiting for a bootstrap in this tree to finish"; flock -s 9; }
. ros2_ws/env.sh

export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
if [ -n "${JAW_TEST_ROS_DOMAIN_ID:-}" ]; then
    echo "run_tests: ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST ROS_DOMAIN_ID=$JAW_TEST_ROS_DOMAIN_ID (given)"
else
    echo "run_tests: ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST; pytest takes a free ROS domain (header)"
fi

# numba compiles the kernels on first use (minutes in a fresh checkout on a loaded machine):
# done here, outside pytest's per-test timeout
python -c 'from jaw_sim_pkg.model.simulate import warm_kernels as w; print(f"run_tests: kernels compiled or loaded in {w():.0f} s")'

rc=0
python -m pytest "$@" || rc=$?
[ -z "${JAW_PYTEST_RC_FILE:-}" ] || echo "$rc" > "$JAW_PYTEST_RC_FILE"
if [ "$rc" = 5 ]; then
    echo "run_tests: FAILED: pytest collected no test (exit 5); a run without tests is no pass" >&2
fi
exit "$rc"
