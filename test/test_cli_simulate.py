"""``igp-sim simulate`` end to end: JSON schema, values, options and errors."""

import contextlib
import io
import json
import math

import pytest

from igp_sim.cli.main import main

CELL_KEYS = {'min', 'min_angle', 'birth_angle', 'death_angle'}
GEOMETRY_KEYS = {'center_distance', 'working_pressure_angle', 'base_pitch', 'contact_ratio',
                 'tip_radius_pinion', 'tip_radius_ring', 'root_radius_pinion',
                 'root_radius_ring', 'interference'}


@pytest.fixture(scope='module')
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp('sim')
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        code = main(['simulate', '--json', '--csv', str(out / 'c.csv'), '--plot',
                     str(out / 'c.png')])
    assert code == 0
    return json.loads(printed.getvalue()), out


def test_json_schema(report):
    data, _ = report
    assert GEOMETRY_KEYS <= set(data['geometry'])
    assert set(data['cells']) == {'V1', 'V2', 'V'}
    for cell in data['cells'].values():
        assert set(cell) == CELL_KEYS
    assert set(data['pressure']) == {'p1', 'p2'}
    for p in data['pressure'].values():
        assert set(p) == {'peak', 'peak_angle', 'min'}
    assert data['parameters']['module'] == 0.003


def test_json_values_are_si(report):
    data, _ = report
    g = data['geometry']
    assert g['center_distance'] == pytest.approx(9.20034e-3, rel=1e-6)
    assert math.degrees(g['working_pressure_angle']) == pytest.approx(23.1861, abs=1e-4)
    v = data['cells']['V']
    assert v['min_angle'] == pytest.approx(math.pi / 13, rel=1e-9)
    assert 1e-8 < v['min'] < 1e-6  # m^3
    assert data['pressure']['p1']['peak'] > 1e7  # Pa


def test_csv_and_plot_written(report):
    _, out = report
    lines = (out / 'c.csv').read_text().splitlines()
    assert lines[0] == 'phi,p1,p2,V1,V2,V'
    assert len(lines) > 4000
    assert (out / 'c.png').stat().st_size > 10_000


def test_flags_override_and_paper_variant(capsys):
    assert main(['simulate', '--json', '--variant', 'paper', '--backlash', '0',
                 '--groove-outlet-edge', '-1', '--groove-inlet-edge', '-1']) == 0
    data = json.loads(capsys.readouterr().out)
    assert data['variant'] == 'paper'
    assert data['parameters']['backlash'] == 0.0
    assert data['parameters']['air_fraction'] == 0.0  # the paper's constant bulk modulus
    assert data['cells']['V1']['min_angle'] == pytest.approx(math.pi / 26, rel=1e-9)
    assert data['cells']['V2']['min_angle'] == pytest.approx(3 * math.pi / 26, rel=1e-9)


def test_bad_value_is_a_clear_error(capsys):
    assert main(['simulate', '--face-width', '-2']) == 2
    err = capsys.readouterr().err
    assert "'face_width'" in err and '-2' in err and '(0, 1]' in err


def test_params_file(tmp_path, capsys):
    f = tmp_path / 'p.yaml'
    f.write_text('/**:\n  ros__parameters:\n    backlash: 0.0\n    sample_rate: 20000.0\n')
    assert main(['simulate', '--json', '--params', str(f)]) == 0
    assert json.loads(capsys.readouterr().out)['parameters']['backlash'] == 0.0


@pytest.mark.parametrize('text, words', [
    ('backlash: [0.0\n', ['p.yaml', 'line 2', 'expected plain YAML']),
    ('backlash: !!python/object:os.system 0\n', ['p.yaml', 'not a valid parameter file']),
    ('- backlash\n- 0.0\n', ['p.yaml', 'expected a mapping', 'got list']),
    ('/**:\n  ros__parameters: 3\n', ['p.yaml', "'/**'", 'ros__parameters']),
    ('backlash: abc\n', ["'backlash'", "'abc'", 'not a number', '[0, 0.001] m']),
])
def test_bad_params_file_is_refused_without_traceback(tmp_path, capsys, text, words):
    f = tmp_path / 'p.yaml'
    f.write_text(text)
    assert main(['simulate', '--params', str(f)]) == 2
    err = capsys.readouterr().err
    assert err.startswith('igp-sim simulate: error: ') and 'Traceback' not in err
    for word in words:
        assert word in err


@pytest.mark.parametrize('rtol', ['-1', '0', 'nan', '1', 'abc'])
def test_rtol_outside_its_range_is_a_usage_error(capsys, rtol):
    with pytest.raises(SystemExit) as exit_:
        main(['simulate', '--rtol', rtol])
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert 'argument --rtol' in err and '[1e-13, 0.1]' in err


@pytest.mark.parametrize('flag, name, words', [
    ('--csv', 'missing/out.csv', ['--csv', 'does not exist']),
    ('--csv', '.', ['--csv', 'is a folder']),
    ('--plot', 'out.xyz', ['--plot', "unknown image type 'xyz'", 'png']),
])
def test_unwritable_outputs_are_refused_before_the_run(tmp_path, capsys, monkeypatch, flag, name,
                                                       words):
    import igp_sim.cli.simulate_command as command

    def no_run(*args, **kwargs):
        raise AssertionError('simulated although the output cannot be written')

    monkeypatch.setattr(command, 'simulate_cycle', no_run)
    monkeypatch.chdir(tmp_path)
    assert main(['simulate', flag, name]) == 2
    err = capsys.readouterr().err
    for word in words:
        assert word in err
    assert list(tmp_path.iterdir()) == []  # the write probe leaves nothing behind


def test_json_reports_the_cells_under_interference(report):
    data, _ = report
    interference = data['geometry']['interference']
    assert interference['cell_volumes'] == 'kinematic'
    for name in ('V1', 'V2'):
        assert set(interference['cells'][name]) == {'area_difference', 'share_of_minimum',
                                                    'sealed_area'}
    v2 = interference['cells']['V2']  # the paper set seals a pocket off V2, about 0.5 %
    assert 1e-3 < v2['share_of_minimum'] < 1e-2 and v2['sealed_area'] > 0
    assert interference['cells']['V1']['sealed_area'] == 0.0


def test_json_reports_the_delivery(report):
    """The delivery block: the sweep metrics' names, SI units, the displacement from the design
    numbers (recomputed here from the geometry it reports) and from the outlines."""
    data, _ = report
    d = data['delivery']
    assert {'flow_mean', 'flow_ripple', 'torque_mean', 'torque_ripple', 'volumetric_efficiency',
            'cross_port_flow', 'displacement', 'displacement_outlines', 'loss_power'} == set(d)
    g, prm = data['geometry'], data['parameters']
    k = prm['teeth_pinion'] / prm['teeth_ring']
    closed = 2 * math.pi * prm['face_width'] * (
        0.5 * (g['tip_radius_pinion'] ** 2 - g['working_radius_pinion'] ** 2
               + k * (g['working_radius_ring'] ** 2 - g['tip_radius_ring'] ** 2))
        - (1 - k) * g['base_pitch'] ** 2 / 24)
    assert d['displacement'] == pytest.approx(closed, rel=1e-12)
    assert d['displacement_outlines'] == pytest.approx(closed, rel=1e-6)
    ideal = closed * prm['speed'] / (2 * math.pi)
    assert d['volumetric_efficiency'] == pytest.approx(d['flow_mean'] / ideal, rel=1e-12)
    assert 0.99 < d['volumetric_efficiency'] < 1.0
    assert d['torque_mean'] * prm['speed'] > d['flow_mean'] * prm['outlet_pressure']
    assert d['cross_port_flow'] == 0.0 and 0 < d['flow_ripple'] < 0.2
