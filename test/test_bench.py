"""``igp-sim bench`` end to end: starts pump_node, drives a profile, summarises (real DDS)."""

from __future__ import annotations

import json
import subprocess
import sys

from igp_sim.cli.main import main

ROS_DOMAIN_ID = 64


def test_two_benches_at_once_each_in_a_domain_of_its_own(ros_env):
    """Two benches started together take two domains (said on stderr and in the summary) and
    each sees only its own pump: no sample missing, none twice, one stream each."""
    first = int(ros_env['ROS_DOMAIN_ID']) + 1
    cmd = [sys.executable, '-m', 'igp_sim.cli.main', 'bench', '--duration', '2.5', '--json',
           '--profile', '0:600rpm, 1:ramp 1200rpm over 0.5s', '-p', 'sample_rate:=5000.0',
           '-p', 'publish_rate:=50.0', '--domain', f'{first}-{first + 2}']
    benches = [subprocess.Popen(cmd, env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                text=True) for _ in range(2)]
    results = [bench.communicate(timeout=120) for bench in benches]
    domains = set()
    for bench, (stdout, stderr) in zip(benches, results):
        assert bench.returncode == 0, stderr
        s = json.loads(stdout)
        assert f'igp-sim bench: DDS domain {s["ros_domain_id"]} (its own' in stderr
        domains.add(s['ros_domain_id'])
        assert s['samples'] > 5000 * 1.5 and s['messages'] * 100 == s['samples']
        assert s['missing'] == 0 and s['duplicated_or_back'] == 0
        assert s['sample_rate_hz'] == 5000.0
        # t is s since the stream start (not epoch seconds); its clock time is in diagnostics
        assert 0.0 <= s['t_first'] < s['t_last'] < 60.0
        assert float(s['diagnostics']['stream_start_s']) > 1e9
        assert s['node_exit_code'] == 0
        assert s['p1_max_pa'] > s['p1_min_pa']
        assert 0.5 < s['real_time_factor_seen'] < 1.5
        assert s['diagnostics']['inputs_rejected'] == '0'
        assert s['profile'] == '0:600rpm, 1:ramp 1200rpm over 0.5s'
    assert len(domains) == 2 and domains <= set(range(first, first + 3))


def test_a_bench_domain_is_leased_once_and_a_busy_one_skipped(tmp_path):
    import socket

    import pytest

    from igp_sim.cli.bench_domain import DomainError, DomainLease, domain_in_use, parse_domains

    assert parse_domains('auto') == range(1, 102) and parse_domains('7') == range(7, 8)
    assert parse_domains('20-22') == range(20, 23)
    for bad in ('x', '5-2', '300', '-1'):
        with pytest.raises(DomainError, match='--domain'):
            parse_domains(bad)
    domains = range(200, 203)  # above any domain the suite uses
    with DomainLease(domains, tmp_path) as a, DomainLease(domains, tmp_path) as b:
        assert (a.domain, b.domain) == (200, 201)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as participant:
        participant.bind(('127.0.0.1', 7400 + 250 * 200 + 10))  # like a DDS participant
        assert domain_in_use(200)
        with DomainLease(domains, tmp_path) as c:
            assert c.domain == 201 and not c.busy
        with DomainLease(range(200, 201), tmp_path) as named:  # asked for: used, said busy
            assert named.domain == 200 and named.busy
    with DomainLease(range(202, 203), tmp_path), pytest.raises(DomainError, match='202'):
        DomainLease(range(202, 203), tmp_path)


def test_bench_rejects_a_bad_profile(capsys):
    """Refused before anything starts (checked in this process: no node, no ROS)."""
    assert main(['bench', '--profile', '0:1500']) == 2
    err = capsys.readouterr().err
    assert 'bad speed' in err and 'rpm' in err


def test_bench_arguments_are_not_ros_arguments_and_bad_ones_are_named(ros_env):
    # -p goes to pump_node only (the bench's own node must not read it as a remap rule)
    cmd = [sys.executable, '-m', 'igp_sim.cli.main', 'bench', '--duration', '1', '-p',
           'bulk_modulus:=abc', '--domain', ros_env['ROS_DOMAIN_ID']]
    out = subprocess.run(cmd, env=ros_env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 2, out.stderr
    assert "parameter 'bulk_modulus' must be a number" in out.stderr
    assert 'pump_node exited with 2 at start' in out.stderr and 'Traceback' not in out.stderr


def test_bench_rejects_a_malformed_profile_file(tmp_path, capsys):
    """Refused before anything starts (checked in this process: no node, no ROS)."""
    bad = tmp_path / 'profile.yaml'
    for text, message in (('profile:\n  - {t: 0, speed: 1500 rpm\n', 'not a valid YAML'),
                          ('profile:\n  - {t: 0, speed: fast}\n', 'bad speed'),
                          ('- 3\n', 'bad segment'), (b'\xff\xfe\x00', 'not a text file')):
        if isinstance(text, bytes):
            bad.write_bytes(text)
        else:
            bad.write_text(text)
        code = main(['bench', '--profile', str(bad)])
        out, err = capsys.readouterr()
        assert code == 2 and 'Traceback' not in err, err
        assert f'{bad}: ' in err and message in err, err
        assert not out


def test_bench_refuses_a_pair_that_cannot_be_built(ros_env):
    """In-range parameters whose geometry cannot be built: refused before the node starts."""
    cmd = [sys.executable, '-m', 'igp_sim.cli.main', 'bench', '--duration', '1', '-p',
           'teeth_ring:=15', '--domain', ros_env['ROS_DOMAIN_ID']]
    out = subprocess.run(cmd, env=ros_env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 2, out.stderr
    assert 'teeth_ring=15' in out.stderr and 'ring base circle' in out.stderr
    assert 'Traceback' not in out.stderr
