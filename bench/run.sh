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
# A ROS domain of this run's own, taken as the tests take theirs (tests/ros_domain.py: a
# flock per domain, and a domain whose DDS port is bound is passed over).  The lock file
# stays open on fd 7 through the exec, so the domain is held until bench/run.py ends.
domain=
for _ in 1 2 3 4 5; do
    read -r id lock < <(python - <<'PY'
import sys
sys.path.insert(0, 'tests')
import ros_domain
try:
    domain, held = ros_domain.take()
except ros_domain.DomainError as error:
    sys.exit(f'bench: {error}')
print(domain, ros_domain.lock_path(domain))
PY
) || { echo "bench: no free ROS domain" >&2; exit 1; }
    exec 7<"$lock"
    if flock -n 7; then domain=$id; break; fi    # taken in between: try again
    exec 7<&-
done
[ -n "$domain" ] || { echo "bench: no free ROS domain" >&2; exit 1; }
export ROS_DOMAIN_ID=$domain
echo "bench: ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST ROS_DOMAIN_ID=$ROS_DOMAIN_ID"
exec python bench/run.py "$@"
