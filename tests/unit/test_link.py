"""Link fault settings (``compensators.link.LinkFaults``) and their place in the run config."""

from compensators import ConfigError, LoopConfig, RunConfig
from compensators.link import LinkFaults
import pytest

LOOP = LoopConfig.make(-1.0, -1.0, samples_per_cycle=12, compensator='linear')


@pytest.mark.parametrize('text', ['loss=5', 'outage=3:0.5', 'rate=2mbit', 'delay=20ms',
                                  'delay=0.02,jitter=5ms,dist=uniform,seed=9,dir=to_plant',
                                  'loss=0.5,rate=100kbit,dir=to_computer'])
def test_text_round_trip(text):
    f = LinkFaults.parse(text)
    assert LinkFaults.parse(f.text()) == f
    again = RunConfig(loop=LOOP, hosts='netns', link=text)
    assert RunConfig.from_dict(again.to_dict()) == again
    assert again.link_faults == f


def test_values():
    f = LinkFaults.parse('delay=20ms,jitter=0.005,rate=2mbit,loss=1.5')
    assert (f.delay, f.jitter, f.rate, f.loss) == (0.02, 0.005, 2e6, 1.5)
    assert f.emulated and not LinkFaults.parse('loss=2').emulated
    assert LinkFaults.parse('') is None


@pytest.mark.parametrize('kw,needle', [
    ({'link': 'loss=5'}, 'hosts netns'),
    ({'hosts': 'cloud'}, 'hosts must be one of'),
    ({'loop_reader': 'best_effort'}, 'lockstep run waits'),
    ({'loop_reader': 'sometimes', 'clock': 'wall'}, 'loop reader must be one of'),
    ({'hosts': 'netns', 'link': 'jitter=11'}, '0 .. 10 s'),
    ({'hosts': 'netns', 'link': 'seed=-1'}, 'seed'),
    ({'hosts': 'netns', 'link': 'dist=cauchy'}, 'link dist'),
])
def test_bad_settings(kw, needle):
    with pytest.raises(ConfigError, match=needle):
        RunConfig(loop=LOOP, **kw)


@pytest.mark.parametrize('reader', ['reliable', 'reliable_newest', 'best_effort'])
def test_loop_readers_of_wall_runs(reader):
    run = RunConfig(loop=LOOP, clock='wall', loop_reader=reader)
    assert RunConfig.from_dict(run.to_dict()).loop_reader == reader
    if reader != 'reliable':
        with pytest.raises(ConfigError, match='lockstep run waits'):
            RunConfig(loop=LOOP, clock='lockstep', loop_reader=reader)


def test_a_drifting_link_delay():
    f = LinkFaults.parse('delay=0:0/2:40ms/4:0.01,dir=to_plant')
    assert f.delay_schedule == ((0.0, 0.0), (2.0, 0.04), (4.0, 0.01)) and f.emulated
    assert f.delay == 0.04                          # the largest: what the run must allow
    for t, want in ((-1.0, 0.0), (1.0, 0.02), (2.0, 0.04), (3.0, 0.025), (9.0, 0.01)):
        assert f.delay_at(t) == pytest.approx(want, abs=1e-15)
    assert LinkFaults.parse(f.text()) == f
    assert LinkFaults.parse('delay=5ms').delay_at(123.0) == 0.005


@pytest.mark.parametrize('text,needle', [
    ('delay=0:0/0:1ms', 'increase'), ('delay=1:0/0.5:1ms', 'increase'),
    ('delay=0:0/x', 'T:D'), ('delay=0:11', 'link delay must be 0 .. 10'),
    ('delay=-1:0', 'increase'), ('delay=0:nan', 'finite'),
])
def test_bad_drifting_delays_are_one_line(text, needle):
    with pytest.raises(ValueError) as ei:
        LinkFaults.parse(text)
    assert needle in str(ei.value) and '\n' not in str(ei.value)
