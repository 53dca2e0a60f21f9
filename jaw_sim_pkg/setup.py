"""Build script of the ament_python package jaw_sim_pkg."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'jaw_sim_pkg'

# The one list of executables: (name, 'module:function').  Each becomes a console script in
# install/jaw_sim_pkg/lib/jaw_sim_pkg/<name>, i.e. what `ros2 run jaw_sim_pkg <name>` starts.
# Only list executables whose module exists (the `rig` node is added with its module).
# The nodes that SIGINT/SIGTERM stop start through nodes.entry: their stop flag goes up
# before their modules load rclpy and numba.
EXECUTABLES = [
    ('rig', 'jaw_sim_pkg.nodes.entry:rig'),
    ('trigger', 'jaw_sim_pkg.nodes.trigger:main'),
    ('summary', 'jaw_sim_pkg.summary:main'),
    ('jaw_simulator', 'jaw_sim_pkg.nodes.entry:jaw_simulator'),
    ('unloading_device', 'jaw_sim_pkg.nodes.entry:unloading_device'),
    ('recorder', 'jaw_sim_pkg.nodes.entry:recorder'),
    ('reproduce', 'jaw_sim_pkg.reproduce.cli:main'),
    ('synth', 'jaw_sim_pkg.diagnosis.cli:synth_main'),
    ('diagnose', 'jaw_sim_pkg.diagnosis.cli:diagnose_main'),
    ('replay', 'jaw_sim_pkg.nodes.replay_node:main'),
    ('experiment', 'jaw_sim_pkg.tools.experiment:main'),
    ('recover', 'jaw_sim_pkg.recording.recover:main'),
]

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    # Data files inside the Python package (read next to the modules, e.g. model/data/*.json).
    package_data={PACKAGE: ['*/data/*']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/config', sorted(glob('config/*.yaml') + glob('config/*.md')
                                                + glob('config/*.json'))),
        ('share/' + PACKAGE + '/launch', sorted(glob('launch/*.launch.py'))),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='Jaw Rig Team',
    maintainer_email='jaw-rig@example.org',
    description='Simulated jaw unloading rig: jaw model coupled to an unloading device model.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [f'{name} = {target}' for name, target in EXECUTABLES],
    },
)
