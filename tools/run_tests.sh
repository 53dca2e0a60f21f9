#!/usr/bin/env bash
# `make test`: bootstrap, then pytest over tests/ and jaw_sim_pkg/test/ (pytest.ini) in the
# workspace environment, with DDS on loopback and a ROS domain of this run's own.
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
export JAW_TEST_ROS_DOMAIN_ID=$((1 + $$ % 101))   # tests/conftest.py sets ROS_DOMAIN_ID to it
export ROS_DOMAIN_ID=$JAW_TEST_ROS_DOMAIN_ID
echo "run_tests: ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST ROS_DOMAIN_ID=$ROS_DOMAIN_ID"

rc=0
python -m pytest "$@" || rc=$?
[ -z "${JAW_PYTEST_RC_FILE:-}" ] || echo "$rc" > "$JAW_PYTEST_RC_FILE"
if [ "$rc" = 5 ]; then
    echo "run_tests: FAILED: pytest collected no test (exit 5); a run without tests is no pass" >&2
fi
exit "$rc"
