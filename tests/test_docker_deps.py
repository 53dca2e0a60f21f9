"""
The Docker image's Python dependencies, checked without a Docker engine (none runs here).

docker/Dockerfile installs the ``# runtime`` section of requirements.in with every version
fixed by requirements.lock (``pip install -c``) into a venv over the image's ROS 2.  These
tests check, statically:

- the Dockerfile installs that section from the lock and nothing else (no apt python3-<lib>,
  no second pip line);
- the image's set (the closure of that section under CPython 3.12, the image's Python) is the
  lock's runtime set (the same closure under this venv's CPython 3.11) less the backports
  only Python < 3.12 needs, and the lock pins every member at the version installed here;
- every module that the executables of setup.py import, directly or through the package, is
  the standard library's, the image's ROS 2's (declared in package.xml), or comes from a
  distribution of that set;
- package.xml declares each runtime requirement by its rosdep key where one exists.
"""

import ast
import importlib.metadata as md
import importlib.util
import pathlib
import re
import sys
import xml.etree.ElementTree as ET

from packaging.markers import default_environment
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

REPO = pathlib.Path(__file__).resolve().parents[1]
PKG = REPO / 'jaw_sim_pkg'

# requirement of requirements.in's runtime section -> its rosdep key (None: rosdep has none;
# mcap comes with the mcap-ros2-support key, which installs it from PyPI)
ROSDEP_KEYS = {
    'numpy': 'python3-numpy', 'scipy': 'python3-scipy', 'numba': 'python3-numba',
    'mcap': None, 'mcap-ros2-support': 'mcap-ros2-support', 'pandas': 'python3-pandas',
    'matplotlib': 'python3-matplotlib', 'tqdm': 'python3-tqdm', 'foxglove-sdk': None,
    'emcee': None, 'distributed': None, 'dask': None, 'threadpoolctl': None,
    # imported by recording/mcap_writer.py; the mcap-ros2-support key installs them with mcap
    'lz4': None, 'zstandard': None,
}
# modules that the image's ROS 2 provides (apt), each with its package.xml key
ROS_MODULES = {
    'rclpy': 'rclpy', 'std_msgs': 'std_msgs', 'rosgraph_msgs': 'rosgraph_msgs',
    'builtin_interfaces': 'builtin_interfaces', 'rcl_interfaces': 'rcl_interfaces',
    'jaw_interfaces': 'jaw_interfaces', 'ament_index_python': 'ament_index_python',
    'yaml': 'python3-yaml',         # a dependency of ROS 2 itself (apt's python3-yaml)
}
# modules found in the package that are not imports of a library
OWN = {'jaw_sim_pkg', '__future__'}
# pulled in only under Python < 3.12 (dask: importlib_metadata; python_version < "3.12", and
# what it pulls in), so in this venv's runtime set and not in the image's
BACKPORTS = {'importlib-metadata', 'zipp', 'lazy-importer'}


def _runtime_names():
    spec = importlib.util.spec_from_file_location('runtime_requirements',
                                                  REPO / 'docker' / 'runtime_requirements.py')
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.runtime_names((REPO / 'requirements.in').read_text())


def _lock():
    pins = {}
    for line in (REPO / 'requirements.lock').read_text().splitlines():
        if line.strip() and not line.startswith('#'):
            name, version = line.split('==')
            pins[canonicalize_name(name)] = version.strip()
    return pins


def _closure(names, python_version: str) -> set:
    """Distributions that ``names`` pull in (Requires-Dist of this venv's metadata)."""
    env = default_environment()
    env.update(python_version=python_version, python_full_version=python_version + '.0')
    todo, seen = [Requirement(n) for n in names], set()
    while todo:
        req = todo.pop()
        name = canonicalize_name(req.name)
        if name in seen:
            continue
        seen.add(name)
        for text in md.requires(name) or ():
            dep = Requirement(text)
            extra_free = dict(env, extra='')
            if dep.marker is None or dep.marker.evaluate(extra_free):
                todo.append(dep)
    return seen


def test_dockerfile_installs_the_runtime_section_from_the_lock_only():
    text = (REPO / 'docker' / 'Dockerfile').read_text()
    body = re.sub(r'#.*', '', text).replace('\\\n', ' ')
    pips = re.findall(r'pip3? install[^&\n]*', body)
    assert len(pips) == 1, pips
    pip = pips[0].split()
    assert pip[pip.index('-c') + 1] == 'requirements.lock'
    assert pip[pip.index('-r') + 1] == 'runtime.txt'
    assert '--ignore-installed' in pip and '--only-binary=:all:' in pip
    assert re.search(r'runtime_requirements\.py requirements\.in > runtime\.txt', body)
    assert '--system-site-packages' in body
    apt = re.findall(r'apt-get install ([^&]*)', body)
    assert apt, 'no apt-get install line'
    libs = [w for w in ' '.join(apt).split() if w.startswith('python3-')]
    assert sorted(libs) == ['python3-dev', 'python3-venv'], libs
    # colcon runs under the venv's Python: the #! of the executables and the numpy headers
    assert re.search(r'python3 "\$\(command -v colcon\)" build', body)
    assert 'Python3_EXECUTABLE="$VIRTUAL_ENV/bin/python3"' in body


def test_image_set_equals_the_lock_runtime_set_and_the_lock_pins_it():
    names = _runtime_names()
    assert set(names) == set(ROSDEP_KEYS), 'map each runtime requirement to its rosdep key'
    image = _closure(names, '3.12')
    here = _closure(names, f'{sys.version_info.major}.{sys.version_info.minor}')
    assert image <= here and here - image <= BACKPORTS, (here - image, image - here)
    lock = _lock()
    missing = sorted(image - set(lock))
    assert not missing, f'pulled in but not pinned by requirements.lock: {missing}'
    for name in image:
        assert md.version(name) == lock[name], f'{name}: venv {md.version(name)}, lock ' \
                                               f'{lock[name]}'
    # the foundations are in it (a closure that lost them would not run the rig)
    assert {'numpy', 'scipy', 'numba', 'llvmlite', 'foxglove-sdk', 'zstandard'} <= image
    # and the test tools are not
    assert not image & {'pytest', 'flake8', 'nbclient', 'websocket-client', 'colcon-core'}


def _executables():
    tree = ast.parse((PKG / 'setup.py').read_text())
    for node in tree.body:
        if isinstance(node, ast.Assign) and node.targets[0].id == 'EXECUTABLES':
            return [t.split(':')[0] for _, t in ast.literal_eval(node.value)]
    raise AssertionError('no EXECUTABLES in setup.py')


def _module_file(module: str) -> pathlib.Path:
    path = PKG / pathlib.Path(*module.split('.'))
    return path / '__init__.py' if path.is_dir() else path.with_suffix('.py')


def _imports(module: str):
    """(own modules, external top-level names) imported anywhere in ``module``'s file."""
    path = _module_file(module)
    package = module if path.name == '__init__.py' else module.rpartition('.')[0]
    own, external = set(), set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split('.')[:len(package.split('.')) - node.level + 1]
                stem = '.'.join(base + ([node.module] if node.module else []))
                targets = [stem] + [f'{stem}.{a.name}' for a in node.names]
            else:
                targets = [node.module] + [f'{node.module}.{a.name}' for a in node.names]
        else:
            continue
        for t in targets:
            if t.split('.')[0] == 'jaw_sim_pkg':
                if _module_file(t).exists():
                    own.add(t)
            else:
                external.add(t.split('.')[0])
    return own, external


def test_every_module_the_executables_import_is_provided():
    todo, seen, external = list(_executables()), set(), set()
    while todo:
        m = todo.pop()
        if m in seen:
            continue
        seen.add(m)
        parts = m.split('.')
        todo += ['.'.join(parts[:i]) for i in range(2, len(parts))]   # parent packages
        own, ext = _imports(m)
        todo += list(own)
        external |= ext
    assert 'jaw_sim_pkg.nodes.live_view' in seen and 'jaw_sim_pkg.model.integrator' in seen
    provided = {}
    image = _closure(_runtime_names(), '3.12')
    for module, dists in md.packages_distributions().items():
        if any(canonicalize_name(d) in image for d in dists):
            provided[module] = dists
    unprovided = sorted(m for m in external - OWN
                        if m not in sys.stdlib_module_names and m not in ROS_MODULES
                        and m not in provided)
    assert not unprovided, f'imported by the executables, not in the image: {unprovided}'
    assert {'numba', 'numpy', 'foxglove', 'mcap_ros2', 'rclpy'} <= external


def test_package_xml_declares_the_runtime_and_ros_dependencies():
    root = ET.parse(PKG / 'package.xml').getroot()
    exec_deps = {e.text for e in root.iter('exec_depend')}
    for name, key in ROSDEP_KEYS.items():
        if key is not None:
            assert key in exec_deps, f'{name}: <exec_depend>{key}</exec_depend> is missing'
    for module, key in ROS_MODULES.items():
        assert key in exec_deps, f'{module}: <exec_depend>{key}</exec_depend> is missing'
