"""
Issue 32, item 12: a record that is a device is refused unread, in bounded time and memory.

The strong form of "without reading it": the command runs in a child whose address space is
capped (``resource.setrlimit``), so a read of /dev/zero into memory would end in a MemoryError
(exit 1) and one of /dev/urandom in the timeout; the refusal is exit 2 within seconds.
"""

import os
import resource
import time

import pytest

#: the child's address-space cap: the interpreter with numpy and the tools, and little more
ADDRESS_SPACE = 3 << 30


def _capped():
    resource.setrlimit(resource.RLIMIT_AS, (ADDRESS_SPACE, ADDRESS_SPACE))


@pytest.mark.timeout(120)
@pytest.mark.parametrize('device', ['/dev/zero', '/dev/urandom'])
def test_a_device_record_is_refused_in_bounded_memory_and_time(cli, tmp_path, device):
    if not os.path.exists(device):
        pytest.skip(f'no {device}')
    t0 = time.monotonic()
    p = cli('roots', '--plant', 'sdof-actuator', '-N', '20', '--excite', f'record:{device}',
            preexec_fn=_capped, timeout=60, cwd=tmp_path)
    assert p.returncode == 2, (p.returncode, p.stderr[-500:])
    assert p.stderr.startswith('hybrid: error: excitation record: ')
    assert 'not a regular file' in p.stderr and p.stderr.count('\n') == 1
    assert time.monotonic() - t0 < 60
    assert list(tmp_path.iterdir()) == []
