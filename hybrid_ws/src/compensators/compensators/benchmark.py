"""
The virtual RTHS benchmark problem (Silva, Gomez, Maghareh, Dyke, Spencer 2020) as a plant.

A three-storey steel frame is split for a real-time hybrid simulation: the first storey's
specimen (mass ``me``, stiffness ``ke``, damping ratio ``ze``) is the physical substructure,
driven by a servo-hydraulic actuator with control-structure interaction; the rest of the
building is the numerical substructure, integrated by the digital computer from the ground
acceleration and the measured restoring force.  This module writes the plant document
(:data:`RTHS_BENCHMARK`) with the benchmark's published numbers:

* the control plant (the force in kN, the servo-valve's state scaled by ``1/(a1 beta0)``):
  servo-valve ``a1 beta0 / (s^2 + beta1 s + beta2)`` on the displacement
  error, actuator ``1 / (s + a3)`` from flow to force, the specimen, the interaction ``a2 s``
  (the specimen's velocity takes flow from the actuator), the sensor gain 1.0261 on the
  measured displacement; ``a1 beta0 = 2.1283e13``, ``beta1 = 425``, ``beta2 = 9.9976e4``,
  ``a2 = 4.2297e6``, ``a3 = 3.3``; ``me = 29.13 kg``, ``ke = 1190e3 N/m``, ``ze = 0.0097``;
* the building of partitioning case 1 of the benchmark's reference code (``Building cases/
  Case_1.mat``: M = 1000 kg per floor, the condensed stiffness and damping matrices below,
  5 % modal damping; modes 3.61, 16.0 and 38.1 Hz), less the specimen, as the computer's
  continuous law (discretised at T with its inputs held), whose output, the numerical
  first storey's displacement, is the actuator's target;
* the all-numerical building under the same ground acceleration as the ``reference`` the
  criteria J4-J9 compare with.

The benchmark's sensor noise, 18-bit converters and +-3.8 V saturation are the rig's
(:mod:`compensators.rig`, ``--rig benchmark``), outside the plant: the plant stays linear.
"""

__all__ = ['RTHS_BENCHMARK', 'BUILDING_K', 'BUILDING_C', 'FLOOR_MASS', 'SOURCE']

#: the benchmark's partitioning case 1 (N/m, N s/m), as published in its reference code
BUILDING_K = ((26054883.879603837, -23133938.877108198, 5937035.463339146),
              (-23133938.877108198, 32560774.186380334, -14419970.777236981),
              (5937035.463339146, -14419970.777236985, 9267275.506224312))
BUILDING_C = ((14084.275745299876, -7873.031460913151, 440.4514988426247),
              (-7873.031460913151, 14943.622937895665, -6348.672096305331),
              (440.45149884262497, -6348.672096305332, 7223.101316804461))
#: kg per floor
FLOOR_MASS = 1000.0
SOURCE = ('Silva, Gomez, Maghareh, Dyke, Spencer, "Benchmark control problem for real-time '
          'hybrid simulation", Mechanical Systems and Signal Processing (2020); the building '
          "(partitioning case 1) and the control plant as in the benchmark's public reference "
          'code (F1_input_file.m, Building cases/Case_1.mat)')


def _doc():
    m = FLOOR_MASS
    # the numerical substructure: the building less the specimen (first storey only)
    mn = [f'({m!r} - me)', repr(m), repr(m)]
    kn = [[repr(v) for v in row] for row in BUILDING_K]
    cn = [[repr(v) for v in row] for row in BUILDING_C]
    kn[0][0] = f'({BUILDING_K[0][0]!r} - ke)'
    cn[0][0] = f'({BUILDING_C[0][0]!r} - 2*ze*sqrt(ke*me))'
    law_a = [[0] * 6 for _ in range(6)]
    for i in range(3):
        law_a[i][i + 3] = 1
        for k in range(3):
            law_a[i + 3][k] = f'-{kn[i][k]}/{mn[i]}'
            law_a[i + 3][k + 3] = f'-{cn[i][k]}/{mn[i]}'
    # inputs: the plant's outputs (measured displacement, measured force): the force acts on
    # the numerical first storey; the ground acceleration on the whole building's mass
    law_b = [[0, 0] for _ in range(6)]
    law_b[3][1] = f'-1000/{mn[0]}'          # the measured force is in kN
    exc_b = [0, 0, 0, f'-{m!r}/{mn[0]}', f'-{m!r}/{mn[1]}', f'-{m!r}/{mn[2]}']
    ref_a = [[0] * 6 for _ in range(6)]
    for i in range(3):
        ref_a[i][i + 3] = 1
        for k in range(3):
            ref_a[i + 3][k] = -BUILDING_K[i][k] / m
            ref_a[i + 3][k + 3] = -BUILDING_C[i][k] / m
    return {
        'name': 'rths-benchmark',
        'description': 'the virtual RTHS benchmark: a three-storey frame whose first storey is '
                       'a physical specimen driven by a servo-hydraulic actuator with '
                       'control-structure interaction; the computer integrates the rest of '
                       'the building (its continuous law, discretised at T) from the ground '
                       "acceleration and the measured force, and commands its first storey's "
                       'displacement',
        'source': SOURCE,
        'parameters': {'me': 29.13, 'ke': 1190e3, 'ze': 0.0097, 'a1b0': 2.1283e13,
                       'a2': 4.2297e6, 'a3': 3.3, 'beta1': 425.0, 'beta2': 9.9976e4,
                       'gain': 1.0261},
        # the specimen's displacement (m) and velocity, the actuator's force (kN), the
        # servo-valve's state sigma = q / (a1 beta0) and its rate: every state of a size the
        # overload check and the identification take as they are
        'states': ['xe', 've', 'fa', 'sv', 'svd'], 'input': 'target',
        'outputs': ['xm', 'fm'],
        'A': [[0, 1, 0, 0, 0],
              ['-ke/me', '-2*ze*sqrt(ke*me)/me', '1000/me', 0, 0],
              [0, '-a2/1000', '-a3', 'a1b0/1000', 0],
              [0, 0, 0, 0, 1],
              [-1, 0, 0, '-beta2', '-beta1']],
        'B': [0, 0, 0, 0, 1],
        'C': [['gain', 0, 0, 0, 0], [0, 0, 1, 0, 0]],
        'law': {'continuous': True, 'A': law_a, 'B': law_b,
                'C': [1, 0, 0, 0, 0, 0], 'D': [0, 0]},
        # the building's first mode (rad/s): what samples per cycle count
        'natural_frequency': 22.69713,
        'period': '1/1024',
        'initial': [0, 0, 0, 0, 0],
        # the specimen's displacement: 50 mm, 13 times the rig's +-3.8 mm command range and
        # 4.5 times what ATS reaches under the scenario's 1.5 m/s^2 chirp; the actuator's
        # force: 100 kN, twice the specimen's restoring force at that displacement.  The
        # servo-valve's states are internal and keep the run's overload limit
        'limits': {'xe': 0.05, 'fa': 100.0},
        'excitation': {'name': 'ground_acceleration', 'unit': 'm/s^2',
                       'law': {'B': exc_b, 'D': 0}},
        'reference': {
            'description': 'the whole building, all numerical, under the same ground motion',
            'states': ['r1', 'r2', 'r3', 's1', 's2', 's3'], 'A': ref_a,
            'E': [0, 0, 0, -1, -1, -1], 'outputs': ['x1', 'x2', 'x3'],
            'C': [[1, 0, 0, 0, 0, 0], [0, 1, 0, 0, 0, 0], [0, 0, 1, 0, 0, 0]],
            'law_storeys': [1, 2]},
    }


#: the benchmark's plant document (a preset of :mod:`compensators.plant`)
RTHS_BENCHMARK = _doc()
