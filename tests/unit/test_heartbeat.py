"""
The heartbeat (:class:`hybrid_tools.meter.Heartbeat`): a silent command shows what it does.

On a terminal, once a command has written nothing for ``quiet`` seconds, one line says what
it does and for how long; the line is erased before the command writes again, and a bar
being drawn is redrawn instead (its time moves between steps).  Off a terminal nothing is
drawn and the streams are left as they are.
"""

import io
import sys
import time

from hybrid_tools import meter
from hybrid_tools.meter import Heartbeat, Meter, status


class _Terminal(io.StringIO):
    def isatty(self):
        return True


def _until(pred, seconds=10.0):
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(0.01)
    return False


def test_a_silent_command_says_what_it_does_and_the_line_goes_before_output(capsys):
    term = _Terminal()
    out_before = sys.stdout
    with Heartbeat('hybrid x', quiet=0.2, stream=term, every=0.05):
        status('x: step one')
        assert _until(lambda: 'x: step one ... ' in term.getvalue())
        shown = len(term.getvalue())
        print('a result')
        # the status line was erased (on the terminal) before the output was written
        assert term.getvalue()[shown:].startswith('\r\x1b[K')
        status('x: step two')
        assert _until(lambda: 'x: step two ... ' in term.getvalue())
    assert sys.stdout is out_before and meter._STATE['beat'] is None
    assert capsys.readouterr().out == 'a result\n'
    # the line is erased at the end too
    assert term.getvalue().endswith('\r\x1b[K')


def test_output_keeps_it_quiet():
    term = _Terminal()
    with Heartbeat('hybrid y', quiet=0.5, stream=term, every=0.05):
        end = time.monotonic() + 1.2
        while time.monotonic() < end:
            sys.stderr.write('')               # nothing written: not output
            print('tick', file=sys.stderr)
            time.sleep(0.1)
    assert ' ... ' not in term.getvalue()


def test_a_bar_is_redrawn_between_its_steps():
    term = _Terminal()
    with Heartbeat('hybrid z', quiet=0.1, stream=term, every=0.05):
        bar = Meter('points', 3, stream=term)
        assert _until(lambda: term.getvalue().count('\rpoints [') >= 4)
        bar.step()
        bar.close()
    text = term.getvalue()
    assert ' ... ' not in text and '1/3' in text
    assert meter._STATE['meter'] is None


def test_off_a_terminal_nothing_is_drawn_and_the_streams_stay():
    plain = io.StringIO()
    out, err = sys.stdout, sys.stderr
    with Heartbeat('hybrid w', quiet=0.05, stream=plain, every=0.02):
        assert sys.stdout is out and sys.stderr is err
        status('w: working')
        time.sleep(0.3)
    assert plain.getvalue() == ''
