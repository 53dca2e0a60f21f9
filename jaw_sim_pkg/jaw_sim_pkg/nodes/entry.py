"""
Console-script entries of the nodes that SIGINT and SIGTERM stop: the stop flag goes up first.

    python -m jaw_sim_pkg.nodes.entry rig --ros-args ...      (what the ``rig`` script runs)

A node's module loads rclpy, numba and the model (about half a second) before its ``main``
can put up ``StopFlag``: a Ctrl-C in that time gave a KeyboardInterrupt traceback, and a
SIGTERM a kill.  After ``main`` returned, the interpreter's shutdown (about half a second
with DDS) put the default actions back: a signal then, the bag already closed, turned exit
0 into a kill.  Each entry puts the flag up before the import, hands it to ``main`` (which
stops at once if it is already set) and ignores both signals once ``main`` is done.
"""

from __future__ import annotations

import importlib
import sys

from .stop_flag import StopFlag

# console-script name -> module whose main(args=None, stop=None) it runs
NODES = {
    'rig': 'jaw_sim_pkg.nodes.rig',
    'recorder': 'jaw_sim_pkg.nodes.recorder_node',
    'jaw_simulator': 'jaw_sim_pkg.nodes.simulator_node',
    'unloading_device': 'jaw_sim_pkg.nodes.device_node',
}


def run(name: str, args=None) -> int:
    """Run node ``name``'s main with the stop flag up from before its import; its exit code."""
    stop = StopFlag()
    return run_main(importlib.import_module(NODES[name]).main, args, stop)


def run_main(main, args=None, stop: StopFlag | None = None) -> int:
    """
    Run ``main(args, stop=...)`` and ignore both signals once it is done.

    What a node module's ``python -m`` runs: there its imports came first.
    """
    try:
        return main(args, stop=StopFlag() if stop is None else stop)
    finally:
        StopFlag.ignore_from_now()


def rig(args=None) -> int:
    """Run the ``rig`` executable."""
    return run('rig', args)


def recorder(args=None) -> int:
    """Run the ``recorder`` executable."""
    return run('recorder', args)


def jaw_simulator(args=None) -> int:
    """Run the ``jaw_simulator`` executable."""
    return run('jaw_simulator', args)


def unloading_device(args=None) -> int:
    """Run the ``unloading_device`` executable."""
    return run('unloading_device', args)


if __name__ == '__main__':
    if len(sys.argv) < 2 or sys.argv[1] not in NODES:
        print(f'entry: give one of {", ".join(NODES)} first', file=sys.stderr)
        sys.exit(2)
    sys.exit(run(sys.argv.pop(1)))
