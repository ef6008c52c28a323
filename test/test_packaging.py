"""The ``ros2 run`` layout: colcon builds the package and installs every executable."""

import ast
from pathlib import Path
import shutil
import subprocess
import sys

from ehservo_ros.rosenv import child_env
import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = 'ehservo_ros'


def _nodes():
    tree = ast.parse((ROOT / 'setup.py').read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Assign) and any(
                getattr(t, 'id', None) == 'NODES' for t in node.targets):
            return [ast.literal_eval(e) for e in node.value.elts]
    raise AssertionError('setup.py defines no NODES list')


@pytest.fixture(scope='module')
def install_dir(tmp_path_factory):
    work = tmp_path_factory.mktemp('colcon')
    src = work / 'src' / PACKAGE
    # a copy, so the build leaves no egg-info or build folders in the checkout
    shutil.copytree(ROOT, src, ignore=shutil.ignore_patterns(
        '.venv', '.git', 'build', 'install', 'log', 'runs', '__pycache__', '*.egg-info',
        '.pytest_cache'))
    colcon = Path(sys.executable).with_name('colcon')
    if not colcon.exists():
        pytest.fail('colcon is not installed: run `make venv`')
    proc = subprocess.run(
        [str(colcon), '--log-base', str(work / 'log'), 'build', '--base-paths', str(work / 'src'),
         '--build-base', str(work / 'build'), '--install-base', str(work / 'install')],
        cwd=work, capture_output=True, text=True, env=child_env(), timeout=300)
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-4000:]
    return work / 'install' / PACKAGE


def test_every_node_is_an_executable_under_lib(install_dir):
    lib = install_dir / 'lib' / PACKAGE
    for name in _nodes() + ['ehservo']:
        exe = lib / name
        assert exe.is_file(), f'{exe} missing: `ros2 run {PACKAGE} {name}` would fail'
        assert exe.stat().st_mode & 0o111


def test_config_and_package_marker_are_installed(install_dir):
    share = install_dir / 'share'
    assert (share / 'ament_index' / 'resource_index' / 'packages' / PACKAGE).is_file()
    assert (share / PACKAGE / 'package.xml').is_file()
    for cfg in (ROOT / 'config').glob('*.yaml'):
        assert (share / PACKAGE / 'config' / cfg.name).is_file(), cfg.name
    for cfg in (ROOT / 'config' / 'experiments').glob('*.yaml'):
        assert (share / PACKAGE / 'config' / 'experiments' / cfg.name).is_file(), cfg.name


def test_installed_tool_runs_from_the_install_tree(install_dir):
    site = next((install_dir / 'lib').glob('python3*/site-packages'))
    env = child_env({'PYTHONPATH': str(site)})
    proc = subprocess.run([sys.executable, str(install_dir / 'lib' / PACKAGE / 'ehservo'),
                           '--help'], capture_output=True, text=True, env=env, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert 'ehservo' in proc.stdout


def _imported_top_level(folder):
    names = set()
    for path in folder.rglob('*.py'):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names |= {a.name.split('.')[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names.add(node.module.split('.')[0])
    return names


def test_every_imported_ros_package_is_an_exec_depend():
    import xml.etree.ElementTree as ET
    share = Path(sys.prefix) / 'share'
    # a ROS package is one whose package.xml is installed (the rclpy / message wheels' share)
    ros = {name for name in _imported_top_level(ROOT / PACKAGE)
           if (share / name / 'package.xml').is_file()}
    assert {'rclpy', 'sensor_msgs', 'trajectory_msgs'} <= ros
    depends = {e.text for e in ET.parse(ROOT / 'package.xml').getroot().iter('exec_depend')}
    assert sorted(ros - depends) == []


@pytest.mark.timeout(300)
def test_editable_install_puts_ehservo_on_path_and_the_nodes_under_lib(tmp_path):
    # the Makefile's install (`pip install --no-deps --no-build-isolation -e .`) into a fresh
    # environment that borrows pip, setuptools and the dependencies of this one
    import venv
    src = tmp_path / 'src'
    shutil.copytree(ROOT, src, ignore=shutil.ignore_patterns(
        '.venv', '.git', 'build', 'install', 'log', 'runs', '__pycache__', '*.egg-info',
        '.pytest_cache'))
    env_dir = tmp_path / 'venv'
    venv.EnvBuilder(with_pip=False).create(env_dir)
    site = next(Path(sys.prefix).glob('lib/python3*/site-packages'))
    env = child_env({'PYTHONPATH': str(site)})
    python = env_dir / 'bin' / 'python'
    proc = subprocess.run([str(python), '-m', 'pip', 'install', '--quiet', '--no-deps',
                           '--no-build-isolation', '-e', '.'], cwd=src, capture_output=True,
                          text=True, env=env, timeout=240)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    for name in _nodes() + ['ehservo']:
        assert (env_dir / 'lib' / PACKAGE / name).is_file(), f'{name} not under lib/{PACKAGE}'
    tool = env_dir / 'bin' / 'ehservo'
    assert tool.is_file(), 'ehservo is not on the PATH of the environment (bin/)'
    # as a newcomer runs it: the environment's bin first on PATH
    env['PATH'] = f'{env_dir / "bin"}:{env.get("PATH", "")}'
    proc = subprocess.run(['ehservo', '--help'], capture_output=True, text=True, env=env,
                          timeout=60, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert 'ehservo' in proc.stdout
