#!/usr/bin/env bash
# `make demo`: bootstrap, then one unloading trial of the simulated rig (writes a bag to bags/
# and prints a summary). Extra arguments go to the rig after --ros-args.
set -euo pipefail
ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$ROOT"

bash tools/bootstrap.sh

# Shared lock on the workspace while it is in use: a bootstrap in this tree waits for the end.
exec 9>"$ROOT/.bootstrap.lock"
flock -s -n 9 || { echo "demo: waiting for a bootstrap in this tree to finish"; flock -s 9; }
. ros2_ws/env.sh

rig=ros2_ws/install/jaw_sim_pkg/lib/jaw_sim_pkg/rig
if [ ! -x "$rig" ]; then
    echo "demo: the rig is not built yet: jaw_sim_pkg has no 'rig' executable ($rig is missing;" \
         "it appears once 'rig' is in EXECUTABLES in jaw_sim_pkg/setup.py). Nothing was run." >&2
    exit 1
fi
exec rig --ros-args -p initial_force:=100.0 "$@"
