"""The ament_python package: manifest, layout, colcon builds and the pip-path install."""

import ast
import os
import re
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
ROS_MODULES = {'rclpy', 'std_msgs', 'diagnostic_msgs', 'rosgraph_msgs', 'rcl_interfaces',
               'ament_index_python', 'builtin_interfaces', 'launch', 'launch_ros'}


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
    for path in [*(ROOT / 'igp_sim').rglob('*.py'), *(ROOT / 'launch').glob('*.py')]:
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                imported |= {a.name.split('.')[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                imported.add(node.module.split('.')[0])
    missing = (imported & ROS_MODULES) - depends
    assert not missing, f'package.xml lacks exec_depend for {sorted(missing)}'


def test_test_depends_are_used_and_the_license_is_shipped():
    for name in (e.text for e in _manifest().findall('test_depend')):
        module = name.removeprefix('python3-')
        assert any(module in p.read_text() for p in (ROOT / 'test').glob('*.py')), \
            f'package.xml declares test_depend {name}, no test uses it'
    assert _manifest().findtext('license') == 'Apache-2.0'
    text = (ROOT / 'LICENSE').read_text()
    assert 'Apache License' in text and 'Version 2.0, January 2004' in text


def test_layout():
    for name in ('package.xml', 'setup.py', 'setup.cfg', 'resource/igp_sim', 'README.md',
                 'igp_sim/__init__.py'):
        assert (ROOT / name).exists(), name
    cfg = (ROOT / 'setup.cfg').read_text()
    assert 'script_dir=$base/lib/igp_sim' in cfg
    assert 'install_scripts=$base/lib/igp_sim' in cfg


@pytest.mark.slow
@pytest.mark.skipif(shutil.which('colcon') is None and not (Path(sys.prefix) / 'bin/colcon')
                    .exists(), reason='colcon not installed')
@pytest.mark.parametrize('symlink', [False, True], ids=['copy', 'symlink-install'])
def test_colcon_build(tmp_path, symlink):
    src = tmp_path / 'src'
    src.mkdir()
    shutil.copytree(ROOT, src / 'igp_sim', ignore=shutil.ignore_patterns(
        '.venv', '.git', 'build', 'install', 'log', '*.egg-info', '__pycache__', 'test'))
    (src / 'igp_sim/test').mkdir()
    shutil.copy(ROOT / 'test/test_package.py', src / 'igp_sim/test')  # for `colcon test`
    colcon = shutil.which('colcon') or str(Path(sys.prefix) / 'bin/colcon')
    cmd = [colcon, 'build', '--base-paths', str(src)] + (['--symlink-install'] if symlink else [])
    env = dict(os.environ, PATH=f'{Path(sys.prefix) / "bin"}:{os.environ.get("PATH", "")}')
    built = subprocess.run(cmd, cwd=tmp_path, check=True, capture_output=True, text=True,
                           env=env, timeout=600)
    # the build ends with the precompile, so the first start loads compiled code (the cache
    # is keyed by content: this copy of the tree finds what the suite compiled, or the build
    # compiles it for both)
    assert re.search(r'igp_sim: (already compiled: loaded|compiled the integrator) in',
                     built.stdout), built.stdout
    prefix = tmp_path / 'install' / 'igp_sim'
    for exe in ('pump_node', 'recorder_node', 'replay_node'):
        assert os.access(prefix / 'lib' / 'igp_sim' / exe, os.X_OK), exe
    assert (prefix / 'share/ament_index/resource_index/packages/igp_sim').exists()
    assert (prefix / 'share/igp_sim/package.xml').exists()
    assert (prefix / 'share/igp_sim/config/pump.yaml').exists()
    for name in LAUNCH_ARGUMENTS:
        assert (prefix / 'share/igp_sim/launch' / name).read_text() == \
            (ROOT / 'launch' / name).read_text()
    if not symlink:
        # the entry script colcon wrote, run where shapely is missing: a message, no traceback
        site, = prefix.glob('lib/python*/site-packages')  # as install/setup.sh puts it
        _assert_names_the_missing_package([str(prefix / 'lib/igp_sim/pump_node')], tmp_path,
                                          dict(env, PYTHONPATH=str(site)))
        # `colcon test` runs pytest (the package declares it), not unittest's zero tests; the
        # count is the JUnit file `colcon test-result` reads
        subprocess.run([colcon, 'test', '--base-paths', str(src), '--pytest-args',
                        'test/test_package.py', '-k', 'manifest or layout'], cwd=tmp_path,
                       check=True, capture_output=True, env=env, timeout=300)
        report = ET.parse(tmp_path / 'build/igp_sim/pytest.xml').getroot()
        suite = report if report.tag == 'testsuite' else report.find('testsuite')
        assert (int(suite.get('tests')), int(suite.get('failures')),
                int(suite.get('errors'))) == (2, 0, 0)


def test_setup_declares_pytest_for_colcon_test():
    """colcon's pytest step runs for a package whose test dependencies (``tests_require`` or
    ``extras_require['test']``) name pytest; package.xml declares it for rosdep."""
    tree = ast.parse((ROOT / 'setup.py').read_text())
    setup_call, = _calls(tree, 'setup')
    keywords = {k.arg: ast.literal_eval(k.value) for k in setup_call.keywords
                if k.arg in ('tests_require', 'extras_require')}
    tests = keywords.get('tests_require', []) + keywords.get('extras_require', {}).get('test', [])
    assert 'pytest' in tests
    assert 'python3-pytest' in {e.text for e in _manifest().findall('test_depend')}


def test_pip_path_install(tmp_path):
    """What `igp-sim ros-install` writes: index marker, node wrappers and share/igp_sim."""
    from igp_sim.ament_install import install

    install(tmp_path)
    assert (tmp_path / 'share/ament_index/resource_index/packages/igp_sim').exists()
    exe = tmp_path / 'lib' / 'igp_sim' / 'igp-sim'
    out = subprocess.run([str(exe), '--help'], capture_output=True, text=True, check=True)
    assert 'simulate' in out.stdout
    _assert_names_the_missing_package([str(tmp_path / 'lib/igp_sim/pump_node')], tmp_path,
                                      dict(os.environ, PYTHONPATH=str(ROOT)))
    env = dict(os.environ, AMENT_PREFIX_PATH=str(tmp_path))
    code = ('from ament_index_python.packages import get_package_prefix;'
            'print(get_package_prefix("igp_sim"))')
    found = subprocess.run([sys.executable, '-c', code], env=env, capture_output=True,
                           text=True, check=True)
    assert found.stdout.strip() == str(tmp_path)
    share = tmp_path / 'share' / 'igp_sim'
    for name in ('package.xml', 'config/pump.yaml', 'launch/pump.launch.py',
                 'launch/bench.launch.py'):
        assert (share / name).read_bytes() == (ROOT / name).read_bytes(), name


_BLOCKER = '''import sys
class _Missing:
    def find_spec(self, name, path=None, target=None):
        if name.split('.')[0] == 'shapely':
            raise ModuleNotFoundError(f"No module named {name!r}", name=name)
sys.meta_path.insert(0, _Missing())
'''


def _assert_names_the_missing_package(command: list[str], tmp_path: Path,
                                      env: dict[str, str] | None = None) -> None:
    """``command`` run in a Python where ``import shapely`` fails (a sitecustomize blocks
    it) exits 2 with one message naming shapely, the Python and what to install."""
    blocker = tmp_path / 'blocker'
    blocker.mkdir(exist_ok=True)
    (blocker / 'sitecustomize.py').write_text(_BLOCKER)
    env = dict(env or os.environ)
    env['PYTHONPATH'] = os.pathsep.join(p for p in (str(blocker), env.get('PYTHONPATH')) if p)
    out = subprocess.run(command, env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 2, out.stderr
    assert 'Traceback' not in out.stderr, out.stderr
    assert 'the Python package shapely (shapely>=2) is not installed for' in out.stderr
    assert "-m pip install 'shapely>=2'" in out.stderr
    assert 'requirements-science.txt' in out.stderr


def test_a_missing_dependency_is_named_not_a_traceback(tmp_path):
    _assert_names_the_missing_package(
        [sys.executable, '-c', 'from igp_sim.entry_points import pump_node; '
         'raise SystemExit(pump_node())'], tmp_path, dict(os.environ, PYTHONPATH=str(ROOT)))


def test_requirement_lists_agree():
    """requirements-science.txt (the apt-ROS line) is igp_sim.dependencies.SCIENCE, and
    requirements.txt is it plus the ROS 2 wheels; setup.py installs the same packages."""
    from igp_sim.dependencies import SCIENCE

    def lines(name):
        text = (ROOT / name).read_text()
        return [line.split('#')[0].strip() for line in text.splitlines()
                if line.split('#')[0].strip()]

    assert lines('requirements-science.txt') == list(SCIENCE.values())
    assert lines('requirements.txt') == ['ros-jazzy-rclpy[fastrtps]',
                                         'ros-jazzy-common-interfaces',
                                         '-r requirements-science.txt']
    tree = ast.parse((ROOT / 'setup.py').read_text())
    setup_call, = _calls(tree, 'setup')
    install, = (ast.literal_eval(k.value) for k in setup_call.keywords
                if k.arg == 'install_requires')
    names = {re.split(r'[<>=\[]', r)[0] for r in SCIENCE.values()}
    assert {re.split(r'[<>=\[]', r)[0] for r in install} - {'setuptools'} == names


def test_ros_install_prints_what_it_wrote(tmp_path, capsys):
    from igp_sim.cli.main import main

    assert main(['ros-install', '--prefix', str(tmp_path)]) == 0
    out = capsys.readouterr().out.splitlines()
    assert str(tmp_path / 'share/igp_sim/launch/pump.launch.py') in out
    assert str(tmp_path / 'share/igp_sim/config/pump.yaml') in out
    assert out[-1].startswith(f'export AMENT_PREFIX_PATH={tmp_path}')


@pytest.mark.slow
def test_wheel_carries_share_files_and_ros_install_finds_them(tmp_path, monkeypatch):
    """A (non-editable) wheel installs share/igp_sim as data files; ros-install copies them."""
    import zipfile

    import igp_sim.ament_install as ament_install

    subprocess.run([sys.executable, '-m', 'pip', 'wheel', '-q', '--no-deps', '-w',
                    str(tmp_path / 'dist'), str(ROOT)],
                   check=True, capture_output=True, timeout=300)
    wheel, = (tmp_path / 'dist').glob('igp_sim-*.whl')
    data = 'igp_sim-0.1.0.data/data/'
    with zipfile.ZipFile(wheel) as archive:
        names = set(archive.namelist())
        for name in ('package.xml', 'config/pump.yaml', 'launch/pump.launch.py',
                     'launch/bench.launch.py'):
            assert f'{data}share/igp_sim/{name}' in names, name
        # where pip puts them: <sys.prefix>/share/igp_sim; no source tree beside the package
        venv = tmp_path / 'venv'
        for name in names:
            if name.startswith(data):
                target = venv / name[len(data):]
                target.parent.mkdir(parents=True, exist_ok=True)
                target.write_bytes(archive.read(name))
    monkeypatch.setattr(sys, 'prefix', str(venv))
    monkeypatch.setattr(ament_install, '__file__', str(tmp_path / 'site/igp_sim/ament_install.py'))
    assert ament_install.share_source() == venv / 'share' / 'igp_sim'
    ament_install.install(tmp_path / 'prefix')
    assert (tmp_path / 'prefix/share/igp_sim/launch/bench.launch.py').read_bytes() == \
        (ROOT / 'launch/bench.launch.py').read_bytes()
    ament_install.install(venv)  # into the wheel's own prefix: the files stay as they are
    assert (venv / 'share/igp_sim/config/pump.yaml').read_bytes() == \
        (ROOT / 'config/pump.yaml').read_bytes()


#: launch file -> the arguments it must declare (README and the files' docstrings list them)
LAUNCH_ARGUMENTS = {
    'pump.launch.py': {'namespace', 'params_file', 'use_sim_time'},
    'bench.launch.py': {'namespace', 'params_file', 'use_sim_time', 'output', 'replay',
                        'topics'},
    'drive.launch.py': {'namespace', 'params_file', 'controller_params_file', 'use_sim_time',
                        'output'},
}


def _calls(tree: ast.AST, name: str) -> list[ast.Call]:
    return [n for n in ast.walk(tree) if isinstance(n, ast.Call) and
            getattr(n.func, 'id', getattr(n.func, 'attr', None)) == name]


@pytest.mark.parametrize('name', sorted(LAUNCH_ARGUMENTS))
def test_launch_file_declares_its_arguments_and_starts_our_nodes(name):
    """Without the launch package: parse the file and read what it declares and starts."""
    tree = ast.parse((ROOT / 'launch' / name).read_text(), name)
    functions = {n.name for n in tree.body if isinstance(n, ast.FunctionDef)}
    assert 'generate_launch_description' in functions
    declared = {call.args[0].value for call in _calls(tree, 'DeclareLaunchArgument')}
    assert declared == LAUNCH_ARGUMENTS[name]
    docstring = ast.get_docstring(tree)
    for argument in declared:
        assert f'  {argument} ' in docstring, f'{argument} undocumented in {name}'
    setup_py = (ROOT / 'setup.py').read_text()
    for node in _calls(tree, 'Node'):
        keywords = {k.arg: k.value for k in node.keywords}
        assert keywords['package'].value == 'igp_sim'
        assert f"'{keywords['executable'].value} = igp_sim.entry_points:" in setup_py
    used = {call.args[0].value for call in _calls(tree, 'LaunchConfiguration')}
    assert used == declared  # every argument is used, none is used undeclared
    default = [c for c in _calls(tree, 'PathJoinSubstitution')]
    assert [e.value for e in default[0].args[0].elts[1:]] == ['config', 'pump.yaml']
    assert (ROOT / 'config' / 'pump.yaml').exists()


def test_readme_and_docs_stand_alone():
    """No link leaves the repository (a clone has no ../shared), no mention of the spec there."""
    import re

    for page in [ROOT / 'README.md', *sorted((ROOT / 'docs').glob('*.md'))]:
        text = page.read_text()
        assert '../shared' not in text, page.name
        for target in re.findall(r'\]\(([^)#\s]+)', text):
            if '://' in target:
                continue
            resolved = (page.parent / target).resolve()
            assert resolved.is_relative_to(ROOT), f'{page.name} links outside: {target}'
