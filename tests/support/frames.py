"""
The issue-32 single-storey frame as a plant document (shared by the tests that use it).

A 1000 kg mass and a 2000 N s/m damper are the computer's continuous law, a 4e5 N/m spring
the specimen, pushed by an actuator with a 10 ms first-order lag; 1024 Hz.
"""

MASS, K, C, TA = 1000.0, 4.0e5, 2000.0, 0.01

FRAME_YAML = f"""\
name: frame
description: a single-storey frame; mass and damper numerical, the spring a specimen
parameters: {{mass: {MASS!r}, k: {K!r}, c: {C!r}, ta: {TA!r}}}
states: [xa]
input: target
outputs: [fm]
A: [['-1/ta']]
B: ['1/ta']
C: [['k']]
law:
  continuous: true
  A: [[0, 1], [0, '-c/mass']]
  B: [[0], ['-1/mass']]
  C: [1, 0]
  D: [0]
natural_frequency: 'sqrt(k/mass)'
period: 1/1024
initial: [0]
"""
