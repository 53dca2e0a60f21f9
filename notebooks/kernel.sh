#!/usr/bin/env bash
# The `jaw-rig` Jupyter kernel: this repository's .venv with the workspace sourced
# (ros2_ws/env.sh), so `import jaw_sim_pkg` works whichever Jupyter starts the kernel.
# Installed by notebooks/install_kernel.py; Jupyter calls it with the connection file.
set -e
source "$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)/../ros2_ws/env.sh"
exec python -m ipykernel_launcher -f "$1"
