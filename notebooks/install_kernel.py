"""
Install the ``jaw-rig`` Jupyter kernel: this repository's venv with the workspace sourced.

    python notebooks/install_kernel.py              # for this user (any Jupyter finds it)
    python notebooks/install_kernel.py --prefix P   # into P/share/jupyter/kernels instead

The notebooks name this kernel in their metadata, so another Jupyter (a system JupyterLab,
VS Code) runs them with this venv and not with an interpreter of its own that happens to be
called "python".  The kernel starts ``notebooks/kernel.sh``, which sources ros2_ws/env.sh
first (run ``make bootstrap`` before).
"""

import argparse
import json
import pathlib
import sys

KERNEL_NAME = 'jaw-rig'
DISPLAY_NAME = 'Python (jaw rig)'
HERE = pathlib.Path(__file__).resolve().parent


def kernel_spec() -> dict:
    """Return the kernel.json content of the jaw-rig kernel."""
    return {'argv': ['/bin/bash', str(HERE / 'kernel.sh'), '{connection_file}'],
            'display_name': DISPLAY_NAME, 'language': 'python',
            'metadata': {'debugger': True}}


def kernel_dir(prefix: str | None) -> pathlib.Path:
    """Return where the kernel goes: the user's Jupyter data dir, or under ``prefix``."""
    if prefix:
        return pathlib.Path(prefix) / 'share' / 'jupyter' / 'kernels' / KERNEL_NAME
    from jupyter_core.paths import jupyter_data_dir
    return pathlib.Path(jupyter_data_dir()) / 'kernels' / KERNEL_NAME


def main(argv=None) -> int:
    """Write kernel.json; print where."""
    ap = argparse.ArgumentParser(prog='python notebooks/install_kernel.py',
                                 description=__doc__.strip().splitlines()[0])
    ap.add_argument('--prefix', help='install under PREFIX/share/jupyter/kernels (e.g. '
                                     'sys.prefix of a Jupyter environment)')
    args = ap.parse_args(argv)
    if not (HERE.parent / 'ros2_ws' / 'env.sh').exists():
        print('install_kernel: ros2_ws/env.sh is missing; run `make bootstrap` first.',
              file=sys.stderr)
        return 2
    target = kernel_dir(args.prefix)
    target.mkdir(parents=True, exist_ok=True)
    (target / 'kernel.json').write_text(json.dumps(kernel_spec(), indent=1) + '\n')
    print(f'installed kernel {KERNEL_NAME!r} ({DISPLAY_NAME}) in {target}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
