"""The atlas over worker processes, and its measured column: each limit bracketed by real runs."""

import json
import os

from cliout import one_line_usage
from compensators.loopconfig import LoopConfig
from compensators.rates import stability_limit
import pytest


def test_the_measured_column_confirms_limits_with_real_runs(nodes, cli, tmp_path):
    # pitch, M_Q = -1 and -0.5, tau = T: each limit bracketed by lockstep runs of the
    # distributed loop at 0.9 and 1.1 times it; the analysis of each recording must find the
    # run below unstable and the run above stable (the exact model's limit, measured)
    out = tmp_path / 'atlas'
    args = ('atlas', '--values=-1,-0.5', '--compensators', 'delay;linear', '--measured',
            '--cycles', '12', '--fine-steps', '10', '--out', str(out))
    p = cli(*args, timeout=600)
    assert p.returncode == 0, p.stderr
    assert '4 of 4 limits confirmed' in p.stdout and '0 run(s) failed' in p.stdout
    table = json.loads((out / 'atlas.json').read_text())
    assert table['measured']['margin'] == 0.1
    for d in table['points']:
        m = d['measured']
        assert m['agrees'] is True
        assert m['below']['stable'] is False and m['above']['stable'] is True
        assert m['below']['n'] == pytest.approx(0.9 * d['limit'], rel=1e-12)
        assert m['above']['n'] == pytest.approx(1.1 * d['limit'], rel=1e-12)
        assert os.path.exists(m['below']['file']) and os.path.exists(m['above']['file'])
        assert m['below']['analytic_radius'] > 1.0 > m['above']['analytic_radius']
    # the recordings are never overwritten without --force
    again = cli(*args)
    line = one_line_usage(again)
    assert 'exists' in line and '--out' in line


def test_atlas_command_writes_table_and_figures(spawn, hybrid_main, tmp_path):
    out = tmp_path / 'atlas'
    p = hybrid_main('atlas', '--values=-1.5,-0.5', '--taus', '0.5,1', '--compensators',
                    'delay linear', '--out', str(out), '--jobs', '2', '--json')
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)
    assert len(d['points']) == 2 * 2 * 2
    assert (out / 'atlas.json').is_file() and (out / 'atlas_limits.png').stat().st_size > 1000
    assert (out / 'atlas_map.png').is_file()
    one = next(q for q in d['points'] if q['compensator'] == 'linear' and q['value'] == -0.5
               and q['tau_over_t'] == 1.0)
    cfg = LoopConfig.make(mq=-0.5, samples_per_cycle=20, compensator='linear')
    assert one['limit'] == stability_limit(cfg).samples_per_cycle
