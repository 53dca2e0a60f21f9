#!/usr/bin/env bash
# `make bench`: bootstrap, install bench/requirements.txt (OpenSim) into .venv where missing,
# then bench/run.py (arguments go to it, e.g. `make bench BENCH_ARGS=--quick`).
set -euo pipefail
ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$ROOT"

bash tools/bootstrap.sh

# Shared lock on the workspace while it is in use: a bootstrap in this tree waits for the end.
exec 9>"$ROOT/.bootstrap.lock"
flock -s -n 9 || { echo "bench: waiting for a bootstrap in this tree to finish"; flock -s 9; }
. ros2_ws/env.sh

# The pins of bench/requirements.txt that .venv does not hold at exactly that version.
missing() {
    python - "$ROOT/bench/requirements.txt" <<'PY'
import importlib.metadata as md
import sys

for line in open(sys.argv[1]):
    req = line.split('#', 1)[0].strip()
    if not req:
        continue
    name, _, version = req.partition('==')
    try:
        ok = md.version(name.strip()) == version.strip()
    except md.PackageNotFoundError:
        ok = False
    if not ok:
        print(req)
PY
}
need=$(missing)
if [ -n "$need" ]; then
    # one installer at a time (two benches); the shared lock above keeps bootstrap's pip out
    exec 8>"$ROOT/.venv/.bench-install.lock"
    flock 8
    need=$(missing)
    if [ -n "$need" ]; then
        echo "bench: installing into .venv:" $need
        python -m pip install --quiet --require-virtualenv -r bench/requirements.txt \
            2> >(grep -v "is ignored: it is neither a file nor a directory" >&2)
        [ -z "$(missing)" ] || { echo "bench: FAILED: could not install $need" >&2; exit 1; }
    fi
    flock -u 8
fi

export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export ROS_DOMAIN_ID=$((1 + $$ % 101))   # a domain of this run's own, as make test does
echo "bench: ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST ROS_DOMAIN_ID=$ROS_DOMAIN_ID"
exec python bench/run.py "$@"
