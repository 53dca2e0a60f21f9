"""
What a new user types, checked: `make help`, the usage line of rig.yaml, the ignore files.

The usage line is read out of rig.yaml's own comment and run from the repository root, so
the comment cannot drift from a command that works.
"""

import pathlib
import re
import shlex
import subprocess
import sys

import yaml

from jaw_sim_pkg.rig import config as rc

REPO = pathlib.Path(__file__).resolve().parents[1]
RIG_YAML = REPO / 'jaw_sim_pkg' / 'config' / 'rig.yaml'


def test_make_help_lists_every_target():
    text = (REPO / 'Makefile').read_text()
    targets = set()
    for line in re.findall(r'^\.PHONY:(.*)$', text, re.M):
        targets |= set(line.split())
    targets.discard('help')
    out = subprocess.run(['make', '-s', 'help'], cwd=REPO, capture_output=True, text=True,
                         check=True).stdout
    listed = set(re.findall(r'^make (\w+)', out, re.M))
    assert targets <= listed, f'not in `make help`: {sorted(targets - listed)}'
    assert {'bench', 'kernel', 'notebooks'} <= listed


def test_rig_yaml_lists_every_parameter_with_its_default():
    params = yaml.safe_load(RIG_YAML.read_text())['/**']['ros__parameters']
    for spec in rc.SPECS:
        if spec.name == 'opener_force':      # unset: the model's tuned value (commented out)
            assert spec.name not in params and f'# {spec.name}:' in RIG_YAML.read_text()
            continue
        assert spec.name in params, spec.name
        value = params[spec.name]
        default = list(spec.default) if isinstance(spec.default, tuple) else spec.default
        assert value == default, (spec.name, value, default)
    assert set(params) <= set(rc.SPEC)


def test_rig_yaml_usage_line_runs_from_the_repository_root():
    text = RIG_YAML.read_text()
    usage = next(line for line in text.splitlines() if line.startswith('#   rig --ros-args'))
    args = shlex.split(usage.lstrip('#').strip())
    assert args[:4] == ['rig', '--ros-args', '--params-file', 'jaw_sim_pkg/config/rig.yaml']
    cmd = [sys.executable, '-m', 'jaw_sim_pkg.nodes.rig'] + args[1:] + [
        '-p', 'auto_trigger:=true', '-p', 'realtime:=false', '-p', 'bag_path:=none']
    r = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=110)
    assert r.returncode == 0, r.stderr[-2000:]
    # the -p after the file wins: the trial ran at 80 N (the threshold the device armed at)
    assert re.search(r'ARMED .*\b80(\.0+)? N', r.stderr), r.stderr[-2000:]
    assert 'TRIAL_DONE' in r.stderr


def test_recordings_and_outputs_are_ignored_by_git_and_docker():
    paths = ['bags/x.mcap', 'bags/experiment/a.mcap', 'bags/experiment/index.csv',
             'bags/experiment/experiment.json', 'reports/figures/fig5.png', 'bench/out/r.md']
    r = subprocess.run(['git', 'check-ignore', *paths], cwd=REPO, capture_output=True,
                       text=True)
    assert sorted(r.stdout.split()) == sorted(paths)
    docker = (REPO / '.dockerignore').read_text().split()
    assert {'bags/**/*.mcap', 'reports/', 'bench/out/', '.venv', 'ros2_ws/build'} <= set(docker)
