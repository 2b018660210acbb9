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
