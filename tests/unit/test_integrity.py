"""
Unit tests of the pure helpers that keep recordings whole and honest (no DDS).

Independent references: rclpy's own YAML parameter parser for the parameters file,
hand-made sequences for the counters (the CDR decoders are in test_cdr.py).
"""

import os
import threading

from compensators import ConfigError, LoopConfig, RunConfig
from compensators.params import RUN_PARAMETERS
from hybrid_common import topics as tp
from hybrid_common.files import check_output, finalize, open_partial, OutputError, partial_path
from hybrid_tools.integrity import sequence_check
import numpy as np
import pytest


def test_sequence_check_counts_start_and_tail_losses():
    c = sequence_check([3, 4, 5, 6], expected=10)          # 0..2 and 7..9 never arrived
    assert (c.received, c.lost, c.reordered, c.duplicated, c.extra) == (4, 6, 0, 0, 0)
    c = sequence_check([0, 2, 1, 2, 3])
    assert (c.lost, c.reordered, c.duplicated) == (0, 1, 1)
    c = sequence_check([0, 1, 2.5, float('nan'), 5], expected=5)
    assert c.invalid == 2 and c.extra == 1 and c.lost == 3
    assert sequence_check(np.arange(100), expected=100).clean
    assert sequence_check([], expected=3).lost == 3


def test_stamp_conversion_never_gives_a_billion_nanoseconds():
    for t in (0.0, 0.9999999999, 1.0, 123.456, 1e6 + 0.9999999996):
        sec, nsec = tp.to_stamp(t)
        assert 0 <= nsec < 1_000_000_000
        assert tp.from_stamp(sec, nsec) == pytest.approx(t, abs=1e-9 * max(1, t))


def test_node_descriptors_come_from_the_one_table():
    from hybrid_common.ros import descriptor
    for p in RUN_PARAMETERS:
        d = descriptor(p)
        if p.kind == 'float':
            assert (d.floating_point_range[0].from_value, d.floating_point_range[0].to_value) == \
                (p.lo, p.hi)
        elif p.kind == 'int':
            assert (d.integer_range[0].from_value, d.integer_range[0].to_value) == (p.lo, p.hi)


@pytest.mark.parametrize('kw,needle', [
    ({'mq': -2000.0}, 'mq'), ({'samples_per_cycle': 1e9}, 'period'),
    ({'alpha0': 1e300}, 'alpha0'), ({'ma': -1e-12}, 'period'),
    ({'compensator': 'corrected:mq=1e308'}, 'corrected mq'),
    ({'compensator': 'coeffs:1e308,1e308'}, 'coefficient'),
    ({'compensator': 'munroe:taps=3,degree=2,advance=1e308'}, 'advance'),
    ({'samples_per_cycle': None, 'period': 1e300}, 'period'),
    ({'samples_per_cycle': None, 'period': 1e-300}, 'period')])
def test_config_refuses_what_the_nodes_refuse(kw, needle):
    args = {'mq': -1.0, 'samples_per_cycle': 20.0}
    args.update(kw)
    with pytest.raises(ConfigError, match=needle):
        LoopConfig.make(**args)


def test_run_size_is_refused_up_front_with_the_estimate():
    loop = LoopConfig.make(-1.0, samples_per_cycle=20)
    with pytest.raises(ConfigError, match=r'2e\+09 plant states .* GB'):
        RunConfig(loop=loop, cycles=1e5, fine_steps=1000)


def test_params_file_reads_back_as_the_run(tmp_path):
    # rclpy's own parser reads the file every node reads; an emoji in the output path too
    from rclpy.parameter import parameter_dict_from_yaml_file, parameter_value_to_python
    from hybrid_tools.launch import write_params
    loop = LoopConfig.make(-0.7, -1.3, samples_per_cycle=9.0, compensator='foh', tau_over_t=0.5)
    run = RunConfig(loop=loop, cycles=1.5, fine_steps=7, clock='lockstep')
    pf = tmp_path / 'p.yaml'
    out = str(tmp_path / 'run \U0001F600.mcap')
    write_params(str(pf), run, 'id-\u00e9', out, progress_dir=str(tmp_path))
    got = parameter_dict_from_yaml_file(str(pf), use_wildcard=True)
    vals = {k: parameter_value_to_python(v.value) for k, v in got.items()}
    for k, v in run.to_dict().items():
        assert vals[k] == v, k
    assert vals['output'] == out and vals['run_id'] == 'id-\u00e9' and vals['force'] is False
    plant = parameter_dict_from_yaml_file(str(pf), target_nodes=['/analog_plant'])
    progress = parameter_value_to_python(plant['progress_file'].value)
    assert progress == str(tmp_path / 'analog_plant.json')


def test_existing_output_and_symlinks_are_never_overwritten(tmp_path):
    out = tmp_path / 'r.mcap'
    out.write_bytes(b'precious')
    with pytest.raises(OutputError, match='already exists'):
        check_output(str(out))
    target = tmp_path / 'target.mcap'
    target.write_bytes(b'target')
    link = tmp_path / 'l.mcap'
    link.symlink_to(target)
    with pytest.raises(OutputError, match='symlink'):
        check_output(str(link))
    # with force the link itself is replaced, never its target
    with open_partial(str(link), force=True) as fh:
        fh.write(b'new')
    finalize(str(link), force=True)
    assert not link.is_symlink() and link.read_bytes() == b'new'
    assert target.read_bytes() == b'target' and out.read_bytes() == b'precious'


def test_partial_is_exclusive_and_finalize_never_clobbers(tmp_path):
    out = str(tmp_path / 'r.mcap')
    fh = open_partial(out)
    with pytest.raises(OutputError, match='another run is writing'):
        check_output(out)
    with pytest.raises(OutputError, match='another run is writing'):
        open_partial(out)
    fh.write(b'mine')
    fh.close()
    with pytest.raises(OutputError, match='interrupted run'):
        check_output(out)                     # the lock is gone: left by an interrupted run
    with open(out, 'wb') as other:
        other.write(b'theirs')                # someone else's file appeared meanwhile
    with pytest.raises(OutputError, match='appeared during the run'):
        finalize(out)
    assert open(out, 'rb').read() == b'theirs'
    assert open(partial_path(out), 'rb').read() == b'mine'
    os.unlink(out)
    assert finalize(out) == out and open(out, 'rb').read() == b'mine'
    assert not os.path.exists(partial_path(out))


def test_unwritable_directory_is_refused(tmp_path):
    with pytest.raises(OutputError, match='cannot write'):
        check_output('/proc/hybrid-test.mcap')
    with pytest.raises(OutputError, match='does not exist'):
        check_output(str(tmp_path / 'no' / 'x.mcap'))


def test_many_threads_check_one_directory_at_once(tmp_path):
    # a sweep starts its runs from a thread pool, all writing into one directory: the
    # writability probe of one thread must never collide with another's
    errors = []
    start = threading.Barrier(16)

    def probe():
        start.wait()
        for i in range(200):
            try:
                check_output(str(tmp_path / f'{threading.get_ident()}-{i}.mcap'))
            except OutputError as e:
                errors.append(str(e))
    threads = [threading.Thread(target=probe) for _ in range(16)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == []
    assert os.listdir(tmp_path) == []                 # every probe removed
