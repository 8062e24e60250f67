"""The compiled integrator's cache is keyed by content.

The same source at another path (a colcon install copies it, ``--symlink-install`` links it)
loads the code compiled here instead of compiling for 20 s again; a changed source does not;
the start-up says when it compiles and, without numba, what speed it still keeps.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from igp_sim.core import jit, startup
from igp_sim.core.pressure import PressureModel
from igp_sim.parameters import ModelParameters

REPO = Path(__file__).resolve().parent.parent

PROBE = '''
import json
from igp_sim.core import jit, startup, stream
before = startup.needs_compiling()
startup.precompile()
stats = [f.stats for f in startup.ENTRY_POINTS]
print(json.dumps({'file': stream.__file__, 'before': before, 'cache_dir': jit.CACHE_DIR,
                  'kernels_dir': jit.cache_dir('igp_sim.core.stream_kernels'),
                  'hits': sum(sum(s.cache_hits.values()) for s in stats),
                  'misses': sum(sum(s.cache_misses.values()) for s in stats)}))
'''


def probe(root: Path, **env: str) -> dict:
    """Run PROBE with the igp_sim package found under ``root``."""
    full = dict(os.environ, PYTHONPATH=str(root), **env)
    done = subprocess.run([sys.executable, '-c', PROBE], cwd=root, env=full,
                          capture_output=True, text=True, timeout=600, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


@pytest.mark.skipif(not jit.ENABLED, reason=f'numba not in use: {jit.DISABLED_REASON}')
def test_the_same_source_elsewhere_loads_the_compiled_code(tmp_path: Path) -> None:
    startup.precompile()  # compiled here (or already cached)
    assert not startup.needs_compiling()
    copy = tmp_path / 'copy'
    shutil.copytree(REPO / 'igp_sim', copy / 'igp_sim',
                    ignore=shutil.ignore_patterns('__pycache__'))  # new paths and mtimes
    linked = tmp_path / 'linked'
    linked.mkdir()
    (linked / 'igp_sim').symlink_to(REPO / 'igp_sim', target_is_directory=True)
    for root in (copy, linked):
        got = probe(root)
        assert got['file'].startswith(str(root))
        assert got['cache_dir'] == jit.CACHE_DIR
        assert got['kernels_dir'] == jit.cache_dir('igp_sim.core.stream_kernels')
        assert got['before'] is False
        assert got['hits'] >= len(startup.ENTRY_POINTS) and got['misses'] == 0
    # a changed source is a new cache for the code compiled from it and for every module that
    # calls into it (stream_kernels calls kernel through stepping), never code compiled from
    # other sources; a module that does not call into it keeps its cache
    kernel = copy / 'igp_sim' / 'core' / 'kernel.py'
    kernel.write_text(kernel.read_text() + '\n# changed\n')
    names = ('igp_sim.core.kernel', 'igp_sim.core.stream_kernels', 'igp_sim.core.hold')
    changed = subprocess.run(
        [sys.executable, '-c', 'from igp_sim.core import jit, startup; '
         f'print(*(jit.cache_dir(n) for n in {names!r}), startup.needs_compiling())'],
        cwd=copy, env=dict(os.environ, PYTHONPATH=str(copy)), capture_output=True, text=True,
        timeout=300, check=True).stdout.split()
    assert changed[0] != jit.cache_dir(names[0]) and changed[1] != jit.cache_dir(names[1])
    assert changed[2] == jit.cache_dir(names[2]) and changed[3] == 'True'


def test_warm_up_says_when_it_compiles(monkeypatch: pytest.MonkeyPatch) -> None:
    info: list[str] = []
    warning: list[str] = []
    monkeypatch.setattr(startup, 'needs_compiling', lambda: jit.ENABLED)
    model = startup.warm_up(ModelParameters(), 20_000.0, 200, [150.0, 0.0, 1e7], info.append,
                            warning.append)
    assert isinstance(model, PressureModel)
    if jit.ENABLED:
        assert len(info) == 2 and not warning
        assert info[0].startswith('compiling the integrator') and jit.CACHE_DIR in info[0]
        assert info[1].startswith('compiled the integrator in ')


def test_without_numba_the_start_up_warns_with_the_speed_it_keeps(pure_python: dict) -> None:
    """IGP_SIM_NO_JIT=1 stands in for a missing numba (the same fallback)."""
    (message,) = pure_python['warm_up_messages']
    assert message.startswith('compiled integrator unavailable (IGP_SIM_NO_JIT=1 is set)')
    assert 'keeps real time only up to about ' in message and 'rpm) at 20000 samples/s' in message
    assert 'pip install -r requirements.txt' in message


def test_the_real_time_speed_limit_follows_the_cost_model() -> None:
    """The compiled integrator keeps real time far above the pump's speed range."""
    model = PressureModel.build(ModelParameters())
    limit = startup.realtime_speed_limit(model, 20_000.0, seconds=0.02)
    assert limit > 0.0 and not math.isnan(limit)
    if jit.ENABLED:
        assert limit > 1100.0  # the parameter table's largest speed, rad/s
    assert startup.speed_text(100 * math.pi) == '314 rad/s (3000 rpm)'


def test_precompile_command_reports_time_and_cache(capsys: pytest.CaptureFixture) -> None:
    from igp_sim.cli.main import main
    assert main(['precompile', '--json']) == 0
    report = json.loads(capsys.readouterr().out)
    assert report['compiled'] is jit.ENABLED and report['cache_dir'] == jit.CACHE_DIR
    assert report['seconds'] >= 0.0
    assert main(['precompile']) == 0
    text = capsys.readouterr().out
    assert 'cache: ' + jit.CACHE_DIR in text and ' s ' in text
