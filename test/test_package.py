"""The ament_python package: manifest, layout, colcon builds and the pip-path install."""

import ast
import os
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
ROS_MODULES = {'rclpy', 'std_msgs', 'diagnostic_msgs', 'rosgraph_msgs', 'rcl_interfaces',
               'ament_index_python', 'builtin_interfaces'}


def _manifest():
    return ET.parse(ROOT / 'package.xml').getroot()


def test_manifest_format_and_build_type():
    root = _manifest()
    assert root.get('format') == '3'
    assert root.findtext('name') == 'igp_sim'
    assert root.find('export').findtext('build_type') == 'ament_python'


def test_exec_depends_cover_every_ros_import():
    depends = {e.text for e in _manifest().findall('exec_depend')}
    imported = set()
    for path in (ROOT / 'igp_sim').rglob('*.py'):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                imported |= {a.name.split('.')[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                imported.add(node.module.split('.')[0])
    missing = (imported & ROS_MODULES) - depends
    assert not missing, f'package.xml lacks exec_depend for {sorted(missing)}'


def test_layout():
    for name in ('package.xml', 'setup.py', 'setup.cfg', 'resource/igp_sim', 'README.md',
                 'igp_sim/__init__.py'):
        assert (ROOT / name).exists(), name
    cfg = (ROOT / 'setup.cfg').read_text()
    assert 'script_dir=$base/lib/igp_sim' in cfg
    assert 'install_scripts=$base/lib/igp_sim' in cfg


@pytest.mark.skipif(shutil.which('colcon') is None and not (Path(sys.prefix) / 'bin/colcon')
                    .exists(), reason='colcon not installed')
@pytest.mark.parametrize('symlink', [False, True], ids=['copy', 'symlink-install'])
def test_colcon_build(tmp_path, symlink):
    src = tmp_path / 'src'
    src.mkdir()
    shutil.copytree(ROOT, src / 'igp_sim', ignore=shutil.ignore_patterns(
        '.venv', '.git', 'build', 'install', 'log', '*.egg-info', '__pycache__', 'test'))
    colcon = shutil.which('colcon') or str(Path(sys.prefix) / 'bin/colcon')
    cmd = [colcon, 'build', '--base-paths', str(src)] + (['--symlink-install'] if symlink else [])
    env = dict(os.environ, PATH=f'{Path(sys.prefix) / "bin"}:{os.environ.get("PATH", "")}')
    subprocess.run(cmd, cwd=tmp_path, check=True, capture_output=True, env=env, timeout=300)
    prefix = tmp_path / 'install' / 'igp_sim'
    for exe in ('pump_node', 'recorder_node', 'replay_node'):
        assert os.access(prefix / 'lib' / 'igp_sim' / exe, os.X_OK), exe
    assert (prefix / 'share/ament_index/resource_index/packages/igp_sim').exists()
    assert (prefix / 'share/igp_sim/package.xml').exists()
    assert (prefix / 'share/igp_sim/config/pump.yaml').exists()


def test_pip_path_install(tmp_path):
    from igp_sim.ament_install import install

    install(tmp_path)
    assert (tmp_path / 'share/ament_index/resource_index/packages/igp_sim').exists()
    exe = tmp_path / 'lib' / 'igp_sim' / 'igp-sim'
    out = subprocess.run([str(exe), '--help'], capture_output=True, text=True, check=True)
    assert 'simulate' in out.stdout
    env = dict(os.environ, AMENT_PREFIX_PATH=str(tmp_path))
    code = ('from ament_index_python.packages import get_package_prefix;'
            'print(get_package_prefix("igp_sim"))')
    found = subprocess.run([sys.executable, '-c', code], env=env, capture_output=True,
                           text=True, check=True)
    assert found.stdout.strip() == str(tmp_path)
