"""The suite's own tiers: a wall-clock run outside the ``wall`` tier fails before it starts."""

from compensators import LoopConfig
from compensators.runconfig import RunConfig
import pytest


def _wall_run():
    loop = LoopConfig.make(-1.0, -1.0, samples_per_cycle=20, compensator='delay')
    return RunConfig(loop=loop, clock='wall', cycles=1.0, fine_steps=5, time_scale=4.0)


@pytest.mark.usefixtures('nodes')
def test_a_wall_run_in_a_test_without_wall_clock_is_refused(tmp_path):
    from hybrid_tools import launch
    with pytest.raises(RuntimeError, match='wall_clock fixture'):
        launch.write_params(str(tmp_path / 'p.yaml'), _wall_run(), 'r', str(tmp_path / 'o.mcap'))
    assert not list(tmp_path.iterdir())


def test_the_cli_fixture_refuses_clock_wall_without_wall_clock(cli, nodes, tmp_path):
    for args in (('--clock', 'wall'), ('--clock=wall',)):
        with pytest.raises(RuntimeError, match='wall_clock fixture'):
            cli('run', '-N', '20', *args, '--out', str(tmp_path / 'w.mcap'))
    assert not list(tmp_path.iterdir())


@pytest.mark.usefixtures('wall_clock')
def test_a_wall_run_is_allowed_with_wall_clock(tmp_path):
    from hybrid_tools import launch
    launch.write_params(str(tmp_path / 'p.yaml'), _wall_run(), 'r', str(tmp_path / 'o.mcap'))
    assert (tmp_path / 'p.yaml').exists()
