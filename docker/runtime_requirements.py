"""
Print the runtime requirements of the rig, one name a line: the image installs these.

They are the names in the ``# runtime`` section of requirements.in (up to the next blank
line); ``pip install -c requirements.lock -r <this output>`` then takes every one of them and
everything they pull in at the lock's exact versions.  tests/test_docker_deps.py reads the
same section with ``runtime_names`` and checks the closure against the lock.

    python3 docker/runtime_requirements.py requirements.in > runtime.txt
"""

import re
import sys

SECTION = '# runtime'


def runtime_names(text: str) -> list:
    """Return the requirement names of the ``# runtime`` section of a requirements.in text."""
    names, inside = [], False
    for line in text.splitlines():
        if line.startswith(SECTION):
            inside = True
            continue
        if inside and not line.strip():
            break
        if inside and not line.startswith('#'):
            names.append(re.split(r'[\s=<>!~;\[#]', line.strip(), maxsplit=1)[0])
    if not names:
        raise SystemExit(f'no "{SECTION}" section in requirements.in')
    return names


if __name__ == '__main__':
    with open(sys.argv[1]) as f:
        print('\n'.join(runtime_names(f.read())))
