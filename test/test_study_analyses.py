"""Sensitivity (Morris, Sobol), tolerance and multi-objective studies: first on functions whose
answers are known (Ishigami's Sobol indices, a linear function's elementary effects, a
normal's tail), then on the pump against cases computed here (an inert parameter, a direct
Monte Carlo, a dense grid's Pareto front)."""

import json
import math

import numpy as np
import pyarrow.parquet as pq
import pytest

from igp_sim.cli.main import main
from igp_sim.parameters import ParameterError
from igp_sim.study import sensitivity, tolerance
from igp_sim.study.executors import LocalExecutor
from igp_sim.study.grooves import ModelCache
from igp_sim.study.metrics import evaluate
from igp_sim.study.optimize import (
    Constraint,
    knee,
    optimize_pareto,
    pareto_indices,
    parse_bounds,
)
from igp_sim.study.space import DesignSpace
from igp_sim.study.store import ResultStore
from igp_sim.study.sweep import run_sweep

EDGES = ['--vary', 'groove_outlet_edge=0.002:0.005', '--vary', 'groove_inlet_edge=0.002:0.005']


def _evaluator(path):
    """``evaluate(points) -> rows`` by a sweep in this process into ``path``."""
    def evaluate_points(points):
        return run_sweep(points, LocalExecutor(1), ResultStore(path), clip=True,
                         progress=False).rows
    return evaluate_points


# --- sensitivity on known functions -----------------------------------------------------------
def test_sobol_indices_of_the_ishigami_function():
    """Ishigami (a = 7, b = 0.1) on [-pi, pi]^3: S1 = 0.3139, 0.4424, 0; ST = 0.5576,
    0.4424, 0.2437 (Saltelli et al., Global Sensitivity Analysis, 2008)."""
    problem = sensitivity.problem(['x1', 'x2', 'x3'], [(-math.pi, math.pi)] * 3)
    x = sensitivity.sample('sobol', problem, 2048, seed=3)
    y = np.sin(x[:, 0]) + 7 * np.sin(x[:, 1]) ** 2 + 0.1 * x[:, 2] ** 4 * np.sin(x[:, 0])
    found = sensitivity.analyze('sobol', problem, x, y, seed=3)
    for name, s1, st in (('x1', 0.3139, 0.5576), ('x2', 0.4424, 0.4424), ('x3', 0.0, 0.2437)):
        assert found[name]['S1'] == pytest.approx(s1, abs=0.04)
        assert found[name]['ST'] == pytest.approx(st, abs=0.04)
        assert 0 < found[name]['S1_conf'] < 0.1


def test_morris_effects_of_a_linear_function_are_its_slopes_times_the_ranges():
    problem = sensitivity.problem(['a', 'b', 'c'], [(0.0, 2.0), (1.0, 4.0), (-1.0, 1.0)])
    x = sensitivity.sample('morris', problem, 12, seed=1)
    y = x @ np.array([3.0, -1.0, 0.0])
    found = sensitivity.analyze('morris', problem, x, y, seed=1)
    assert found['a']['mu_star'] == pytest.approx(6.0)
    assert found['b']['mu_star'] == pytest.approx(3.0)
    assert found['c']['mu_star'] == 0.0
    assert found['a']['sigma'] == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize('method, samples, words', [
    ('sobol', 12, 'power of 2 (e.g. 8 or 16)'), ('morris', 1, 'at least 2'),
    ('fast', 8, 'valid: morris, sobol'),
])
def test_sensitivity_refusals(method, samples, words):
    problem = sensitivity.problem(['a'], [(0.0, 1.0)])
    with pytest.raises(ParameterError, match=words.replace('(', r'\(').replace(')', r'\)')):
        sensitivity.sample(method, problem, samples)


# --- sensitivity of the pump --------------------------------------------------------------------
def test_an_inert_parameter_has_no_effect_on_the_pump(tmp_path):
    """With constant beta (air_fraction 0) the polytropic index of the free air does nothing:
    its Morris effects and its Sobol indices are exactly 0, the groove edge's are not."""
    space = DesignSpace((parse_bounds('groove_outlet_edge=0.003:0.0045'),
                         parse_bounds('polytropic_index=1.0:1.4')), {'air_fraction': 0.0})
    morris = sensitivity.run_sensitivity(space, 'morris', 4, ['p1_peak', 'loss_power'],
                                         _evaluator(tmp_path / 'm.parquet'))
    assert morris['distinct_points'] < morris['runs'] == 12
    for metric in ('p1_peak', 'loss_power'):
        indices = morris['metrics'][metric]['indices']
        assert indices['polytropic_index']['mu_star'] == 0.0
        assert indices['groove_outlet_edge']['mu_star'] > 0.05 * morris['metrics'][metric]['mean']
    sobol = sensitivity.run_sensitivity(space, 'sobol', 8, ['p1_peak'],
                                        _evaluator(tmp_path / 's.parquet'))
    indices = sobol['metrics']['p1_peak']['indices']
    assert indices['polytropic_index']['ST'] == 0.0
    assert indices['polytropic_index']['S1'] == 0.0
    assert indices['groove_outlet_edge']['ST'] > 0.5
    assert sobol['runs'] == 8 * 4 and len(pq.read_table(tmp_path / 's.parquet')) <= 32


def test_sensitivity_command_json_plot_and_failed_points(tmp_path, capsys):
    out, plots = tmp_path / 'sens.parquet', tmp_path / 'plots'
    assert main(['sensitivity', *EDGES, '--vary', 'teeth_ring=14:19', '--method', 'morris',
                 '--samples', '3', '--metrics', 'p1_peak', '--out', str(out), '--plot',
                 str(plots), '--workers', '1', '--json', '--no-progress']) == 0
    result = json.loads(capsys.readouterr().out)
    # teeth_ring 14-15 is no internal pair: those runs are not ok and bias any estimate
    assert result['metrics']['p1_peak']['indices'] is None
    assert 'not ok' in result['metrics']['p1_peak']['reason']
    assert main(['sensitivity', *EDGES, '--method', 'morris', '--samples', '3', '--out',
                 str(tmp_path / 'b.parquet'), '--plot', str(plots), '--workers', '1',
                 '--no-progress']) == 0
    text = capsys.readouterr().out
    assert 'p1_peak (mu_star): groove_outlet_edge' in text
    assert (plots / 'sensitivity_p1_peak.png').exists()
    assert '| groove_outlet_edge |' in (plots / 'report.md').read_text()
    assert main(['sensitivity', *EDGES, '--method', 'sobol', '--samples', '1000000',
                 '--out', str(tmp_path / 'c.parquet'), '--no-progress']) == 2
    assert 'is 4,000,000 points; the limit is 1,000,000' in capsys.readouterr().err


# --- tolerance --------------------------------------------------------------------------------
def test_wilson_interval_and_a_normal_tail():
    low, high = tolerance.wilson_interval(0, 10)
    assert low == 0.0 and high == pytest.approx(0.2775, abs=1e-4)
    normal = tolerance.parse_distribution('backlash=normal:0:1')
    x = tolerance.draw([normal], 20000, 'mc', seed=5)[:, 0]
    limit = tolerance.Limit('p1_peak', '>', 1.6448536269514722)  # the 95 % quantile
    found = tolerance.summarize(x, [limit])['limits'][str(limit)]
    assert found['ci95'][0] < 0.05 < found['ci95'][1]
    band = tolerance.parse_distribution('backlash=truncnormal:6e-5:1e-5:5e-5:7e-5')
    y = tolerance.draw([band], 2000, 'lhs', seed=1)[:, 0]
    assert 5e-5 <= y.min() and y.max() <= 7e-5
    assert np.mean(y) == pytest.approx(6e-5, rel=1e-3)  # symmetric band


@pytest.mark.parametrize('text, words', [
    ('backlash=normal:6e-5', 'normal takes MEAN:SD'), ('backlash=gamma:1:2', 'unknown'),
    ('backlash=normal:6e-5:-1', 'SD must be > 0'), ('backlash=uniform:2:1', 'LOW must be'),
    ('tip_convention=uniform:0:1', 'not numeric'), ('nonsense=normal:0:1', 'unknown parameter'),
])
def test_distribution_errors_name_the_problem(text, words):
    with pytest.raises(ParameterError, match=words):
        tolerance.parse_distribution(text)


def test_tolerance_probability_agrees_with_a_direct_monte_carlo(tmp_path):
    """P(p1_peak > 40 MPa) for an outlet groove edge ~ N(4.2 mm, 0.3 mm): the study's
    estimate against our own draws evaluated point by point (another seed)."""
    edge = tolerance.parse_distribution('groove_outlet_edge=normal:0.0042:0.0003')
    limit = tolerance.parse_limit('p1_peak>40e6', ['p1_peak'])
    n = 200
    found = tolerance.run_tolerance([edge], {}, n, ['p1_peak'], [limit],
                                    _evaluator(tmp_path / 't.parquet'), 'mc', seed=2)
    p = found['metrics']['p1_peak']['limits']['p1_peak>4e+07']
    assert found['not_ok'] == 0 and p['of'] == n
    rng = np.random.default_rng(12345)
    cache = ModelCache(clip=True)
    direct = [evaluate({'groove_outlet_edge': float(e)}, cache)['p1_peak']
              for e in rng.normal(0.0042, 0.0003, n)]
    q = float(np.mean(np.array(direct) > 40e6))
    assert 0.05 < q < 0.5
    assert p['ci95'][0] <= q <= p['ci95'][1] or \
        abs(p['probability'] - q) < 1.96 * math.sqrt(2 * q * (1 - q) / n)
    low, high = tolerance.wilson_interval(p['beyond'], n)
    assert (low, high) == tuple(p['ci95'])


def test_tolerance_command(tmp_path, capsys):
    plots = tmp_path / 'tp'
    assert main(['tolerance', '--dist', 'groove_outlet_edge=normal:0.0042:0.0003', '--dist',
                 'speed=uniform:1400rpm:1600rpm', '--samples', '40', '--design', 'lhs',
                 '--limit', 'p1_peak>40e6', '--out', str(tmp_path / 't.parquet'), '--plot',
                 str(plots), '--workers', '1', '--json', '--no-progress']) == 0
    result = json.loads(capsys.readouterr().out)
    entry = result['metrics']['p1_peak']
    assert entry['n'] == 40 and entry['q05'] < entry['median'] < entry['q95']
    assert 'p1_peak>4e+07' in entry['limits'] and 'values' not in result
    assert (plots / 'tolerance_p1_peak.png').exists()
    assert 'P(p1_peak>4e+07)' in (plots / 'report.md').read_text()
    assert main(['tolerance', '--dist', 'backlash=normal:6e-5:1e-5', '--limit', 'peak>1',
                 '--out', str(tmp_path / 'u.parquet'), '--no-progress']) == 2
    assert "'peak' is not a metric" in capsys.readouterr().err


# --- several objectives -----------------------------------------------------------------------
def test_pareto_indices_against_brute_force():
    rng = np.random.default_rng(0)
    values = rng.random((200, 2))
    front = set(pareto_indices(values).tolist())
    for i, v in enumerate(values):
        dominated = any(np.all(w <= v) and np.any(w < v) for w in values)
        assert (i in front) == (not dominated)
    assert knee(np.array([[0.0, 1.0], [0.4, 0.4], [1.0, 0.0]])) == 1


def _hypervolume(points, reference):
    """Area dominated by 2-D points (minimised) up to ``reference``."""
    pts = sorted(map(tuple, points))
    area, last = 0.0, reference[1]
    for x, y in pts:
        if y < last:
            area += (reference[0] - x) * (last - y)
            last = y
    return area


def test_two_objectives_front_against_a_dense_grid(tmp_path):
    """NSGA-II's front of (p1_peak, loss_power) over both groove edges covers nearly the
    hypervolume of a 15 x 15 grid's front, and no grid point beats one of its points by
    more than 2 % in both objectives."""
    space = DesignSpace((parse_bounds('groove_outlet_edge=0.002:0.005'),
                         parse_bounds('groove_inlet_edge=0.002:0.005')))
    report = optimize_pareto(space, [('p1_peak', 1.0), ('loss_power', 1.0)], [],
                             LocalExecutor(1), generations=10, popsize=8, seed=1,
                             out=str(tmp_path / 'o.parquet'), progress=False)
    front = np.array([[r['p1_peak'], r['loss_power']] for r in report['pareto']])
    assert len(front) >= 5 and report['chosen'] in report['pareto']
    edges = np.linspace(0.002, 0.005, 15)
    cache = ModelCache(clip=True)
    grid = np.array([[r['p1_peak'], r['loss_power']] for r in
                     (evaluate({'groove_outlet_edge': a, 'groove_inlet_edge': b}, cache)
                      for a in edges for b in edges) if r['status'] == 'ok'])
    best = grid[pareto_indices(grid)]
    reference = np.maximum(grid.max(axis=0), front.max(axis=0))
    assert _hypervolume(front, reference) >= 0.95 * _hypervolume(best, reference)
    for point in front:
        assert not np.any(np.all(grid < 0.98 * point, axis=1))


def test_optimize_with_two_objectives_writes_the_pareto_set(tmp_path, capsys):
    pareto, plots = tmp_path / 'front.parquet', tmp_path / 'op'
    assert main(['optimize', *EDGES, '--minimize', 'p1_peak', '--minimize', 'loss_power',
                 '--subject-to', 'loss_power<=6', '--maxiter', '3', '--popsize', '4',
                 '--workers', '1', '--out', str(tmp_path / 'all.parquet'), '--pareto',
                 str(pareto), '--plot', str(plots), '--no-progress']) == 0
    text = capsys.readouterr().out
    assert 'Pareto set of p1_peak, loss_power' in text and '<- chosen (knee)' in text
    rows = pq.read_table(pareto).to_pylist()
    assert rows and all(r['loss_power'] <= 6 and r['status'] == 'ok' for r in rows)
    values = np.array([[r['p1_peak'], r['loss_power']] for r in rows])
    assert len(pareto_indices(values)) == len(rows)  # none dominates another
    assert (plots / 'pareto_front.png').exists() and 'chosen' in (plots / 'report.md').read_text()
    assert Constraint('loss_power', '<=', 6).violation(rows[0]) == 0.0
