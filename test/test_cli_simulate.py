"""``igp-sim simulate`` end to end: JSON schema, values, options and errors."""

import json
import math
import subprocess
import sys

import pytest

from igp_sim.cli.main import main

CELL_KEYS = {'min', 'min_angle', 'birth_angle', 'death_angle'}
GEOMETRY_KEYS = {'center_distance', 'working_pressure_angle', 'base_pitch', 'contact_ratio',
                 'tip_radius_pinion', 'tip_radius_ring', 'root_radius_pinion',
                 'root_radius_ring', 'interference'}


@pytest.fixture(scope='module')
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp('sim')
    proc = subprocess.run(
        [sys.executable, '-m', 'igp_sim', 'simulate', '--json', '--csv', str(out / 'c.csv'),
         '--plot', str(out / 'c.png')], capture_output=True, text=True, check=True)
    return json.loads(proc.stdout), out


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
