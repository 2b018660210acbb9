"""
Benchmark of the live view's cost to a wall run (not a test).

Runs the 2 ms wall loop of ``bench_realtime`` (200 samples per cycle, so that a stall does not
end the run in overload; tau = T, latched release) alternately without ``--live`` and with it
and a viewer watching every channel (the tests' own WebSocket client,
``tests/support/wsclient.py``), ``--repeats`` times each, and prints per run: realised delay
p50/p99/max (in T), late outputs, missed frames, messages lost, and for the live runs how many
of the recorded messages the viewer received.
``--seconds S`` sets each run's length (default 10), ``--period`` the wall period (0.002).
"""

import argparse
import os
import socket
import sys
import tempfile
import threading

from bench_realtime import loop_run

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), '..', 'tests',
                                'support'))
from wsclient import connect_until_up, watch  # noqa: E402  (the tests' client)


#: samples per cycle of the benchmark's loop
SPC = 200


def _free_port():
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


def live_run(tmp, t_wall, seconds):
    """One wall run served live with a viewer subscribed from its start."""
    port = _free_port()
    url = f'ws://127.0.0.1:{port}'
    seen = {}

    def viewer():
        connect_until_up(url, timeout=60)
        seen['got'] = watch(url, timeout=seconds + 120)[2]
    th = threading.Thread(target=viewer, daemon=True)
    th.start()
    r = loop_run(tmp, t_wall, seconds, 'latched', spc=SPC, live=f'127.0.0.1:{port}',
                 live_wait=20.0)
    th.join(30)
    r['viewer'] = len(seen.get('got', ()))
    return r


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    p.add_argument('--seconds', type=float, default=10.0)
    p.add_argument('--period', type=float, default=0.002)
    p.add_argument('--repeats', type=int, default=3)
    args = p.parse_args()
    print(f'wall runs of {args.seconds:g} s at T = {args.period * 1e3:g} ms (latched), '
          'delays in T')
    head = (f'{"live":5} {"delay p50/p99/max":>19} {"late":>5} {"missed":>6} {"lost":>4} '
            f'{"viewer/recorded":>16}')
    print(head + '\n' + '-' * len(head))
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(args.repeats):
            for live in (False, True):
                r = (live_run(tmp, args.period, args.seconds) if live else
                     loop_run(tmp, args.period, args.seconds, 'latched', spc=SPC))
                v = f'{r["viewer"]}/{r["recorded"]}' if live else '-'
                print(f'{"yes" if live else "no":5} {r["p50"]:5.2f}/{r["p99"]:5.2f}/'
                      f'{r["max"]:6.2f} {r["late"] if r["late"] is not None else "-":>5} '
                      f'{r["missed"]:6d} {r["lost"]:4d} {v:>16}', flush=True)


if __name__ == '__main__':
    main()
