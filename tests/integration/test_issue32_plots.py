"""
Issue 32 items 21 and 19: ``hybrid analyze --plot`` of every kind of recording, and its text.

One short lockstep run of each kind (excited, a plant with a continuous law, through a rig,
ATS, the benchmark with its rig), made once for the module: ``analyze --plot`` must draw each
one's figure (a valid PNG of nonzero size) after printing its text, and a figure that fails
(no room left for it, or an error while drawing) must leave the text printed, with one line on
stderr and exit 1.  The text of an excited analysis never ends its identified roots with
nothing after them, and the principal roots of the plant with a continuous law are the images
of its continuous loop's roots (derived here from the worked example's matrices).
"""

import struct
import subprocess
import sys

from docblocks import blocks
import numpy as np
import pytest
from tinyfs import tiny_filesystem

T = 1.0 / 1024
_BENCH = ('--plant', 'rths-benchmark', '--excite', 'chirp:f0=0.5,f1=8,duration=0.15,amp=1',
          '--problem-time', '0.15', '--fine-steps', '2')
_SDOF = ('--plant', 'sdof-actuator', '-N', '40', '--excite', 'sine:f=1,amp=1', '--cycles', '2',
         '--fine-steps', '2')
#: the kinds of recording, each the arguments of its run (the law's plant file added below)
KINDS = {
    'excited': _SDOF + ('-c', 'linear'),
    'law': ('-c', 'munroe:taps=2,degree=1,advance=11.24', '--excite', 'sine:f=2,amp=1',
            '--problem-time', '0.15', '--fine-steps', '2'),
    'rig': _SDOF + ('-c', 'linear', '--rig', 'noise=1e-5:1e-4,seed=2'),
    'ats': _BENCH + ('-c', 'ats'),
    'benchmark': _BENCH + ('-c', 'linear', '--rig', 'benchmark,seed=1'),
}


def _hybrid(*args, timeout=600, **kw):
    return subprocess.run([sys.executable, '-m', 'hybrid_tools', *map(str, args)],
                          capture_output=True, text=True, timeout=timeout, **kw)


@pytest.fixture(scope='module')
def recordings(nodes, tmp_path_factory):
    """Run each kind once (lockstep, short); return {kind: recording path}."""
    d = tmp_path_factory.mktemp('kinds')
    doc = [b for b in blocks('docs/plant-documents.md') if b.note == 'file single-storey.yaml']
    plant = d / 'single-storey.yaml'
    plant.write_text(doc[0].text + '\n', encoding='utf-8')
    out = {}
    for kind, args in KINDS.items():
        extra = ('--plant', plant) if kind == 'law' else ()
        path = d / f'{kind}.mcap'
        p = _hybrid('run', *extra, *args, '--out', path)
        assert p.returncode == 0, f'{kind}: {p.stderr}'
        out[kind] = path
    return out


def _png_size(path):
    """Return (width, height) of a PNG, checking its signature and header chunk."""
    data = path.read_bytes()
    assert data[:8] == b'\x89PNG\r\n\x1a\n' and data[12:16] == b'IHDR'
    return struct.unpack('>II', data[16:24])


def _identified_block_is_never_empty(text):
    lines = text.split('\n')
    for i, line in enumerate(lines):
        if line.startswith('identified roots'):
            if line.endswith(':'):
                assert lines[i + 1].startswith('  s = '), line
            else:
                assert 'none' in line and '(' in line, line       # and it says why
            return
    raise AssertionError('no identified roots line')


@pytest.mark.parametrize('kind', list(KINDS))
def test_analyze_plot_draws_every_kind_of_recording(recordings, tmp_path, kind):
    png = tmp_path / f'{kind}.png'
    p = _hybrid('analyze', recordings[kind], '--plot', png)
    assert p.returncode == 0, p.stderr
    assert 'internal error' not in p.stderr and 'Traceback' not in p.stderr
    assert 'verdict: ' in p.stdout
    _identified_block_is_never_empty(p.stdout)
    w, h = _png_size(png)
    assert w > 100 and h > 100 and png.stat().st_size > 10_000
    import matplotlib.image
    img = matplotlib.image.imread(str(png))
    assert img.shape[:2] == (h, w) and float(np.std(img)) > 0      # not a blank sheet


def test_the_continuous_law_s_principal_roots_are_its_continuous_loop_s(recordings):
    p = _hybrid('analyze', recordings['law'])
    assert p.returncode == 0, p.stderr
    lines = p.stdout.split('\n')
    at = next(i for i, ln in enumerate(lines) if ln.startswith('analytic roots'))
    rows = []
    for ln in lines[at + 1:]:
        if not ln.startswith('  s = '):
            break
        parts = ln.split()
        rows.append((complex(float(parts[2]), float(parts[3].rstrip('j'))), parts[-1]))
    # the worked example's continuous loop: states xa, x, v
    mass, k, c, ta = 1000.0, 4.0e5, 2000.0, 0.01
    sc = np.linalg.eigvals(np.array([[-1 / ta, 1 / ta, 0], [0, 0, 1],
                                     [-k / mass, 0, -c / mass]]))
    z = np.array([np.exp(s * T) for s, _ in rows])
    nearest = {int(np.argmin(np.abs(z - np.exp(s * T)))) for s in sc}
    assert len(nearest) == sc.size
    assert [i for i, (_, label) in enumerate(rows) if label == 'principal'] == sorted(nearest)
    assert all(label in ('principal', 'extra') for _, label in rows)
    # the run starts at rest: nothing to identify, and the text says why
    ident = next(ln for ln in lines if ln.startswith('identified roots'))
    assert ident.startswith('identified roots: none') and 'excitation' in ident


def test_a_figure_with_no_room_leaves_the_text_and_fails_in_one_line(recordings, tmp_path):
    with tiny_filesystem(tmp_path / 'tiny', size='24k') as tiny:
        png = tiny / 'full.png'
        p = _hybrid('analyze', recordings['benchmark'], '--plot', png)
        assert p.returncode == 1, p.stderr
        assert 'verdict: ' in p.stdout and 'RTHS criteria' in p.stdout
        assert p.stderr.startswith('hybrid: error: --plot ') and p.stderr.count('\n') == 1
        assert 'internal error' not in p.stderr
        assert not png.exists()                 # whole or not at all
        j = _hybrid('analyze', recordings['benchmark'], '--json', '--plot', png)
        assert j.returncode == 1 and j.stdout.lstrip().startswith('{"file"')


def test_a_figure_that_fails_to_draw_leaves_the_text(recordings, tmp_path, hybrid_main,
                                                     monkeypatch):
    from hybrid_tools.commands import recordings as cmd

    def broken(rec, result, path):
        raise RuntimeError('a drawing failed\non two lines')
    monkeypatch.setattr(cmd, 'run_figure', broken)
    png = tmp_path / 'x.png'
    p = hybrid_main('analyze', recordings['ats'], '--plot', png)
    assert p.returncode == 1
    assert 'verdict: ' in p.stdout and 'analytic roots' in p.stdout
    assert p.stderr == (f'hybrid: error: --plot {png}: the figure could not be drawn '
                        '(RuntimeError: a drawing failed on two lines)\n')
    assert not png.exists()
