"""Importing the core limits BLAS to one thread, unless the user chose a number."""

import os
import sys

import pytest


@pytest.mark.parametrize('given,expected', [(None, '1'), ('3', '3')])
def test_one_blas_thread_unless_the_user_set_it(spawn, given, expected):
    env = {k: v for k, v in os.environ.items() if k != 'OPENBLAS_NUM_THREADS'}
    if given is not None:
        env['OPENBLAS_NUM_THREADS'] = given
    code = ('import compensators, os, numpy; print(os.environ["OPENBLAS_NUM_THREADS"])')
    out = spawn.run([sys.executable, '-c', code], env=env, capture_output=True, text=True,
                    check=True).stdout.split()
    assert out == [expected]
