"""
The Foxglove layout (``docs/foxglove-layout.json``): one home, and paths that name their fields.

The file must be what :func:`hybrid_tools.layout.layout_text` builds; every series path
``TOPIC.position[i]`` must point, in that topic's field layout, at the field its label names
(checked against the field tuples of ``hybrid_common.topics`` read independently here), and
every panel the layout tree names must be configured.
"""

import json
import re

from hybrid_common import topics as tp
from hybrid_tools.layout import foxglove_layout, layout_text
from paths import REPO
import pytest

FIELDS = {tp.STATE: tp.state_fields(), tp.OUTPUT: tp.output_fields(),
          tp.APPLIED: tp.APPLIED_FIELDS, tp.GUARD_STATUS: tp.GUARD_FIELDS}
#: what each label plots
LABELS = {'Q': 'Q', 'alpha': 'alpha', 'm (computed)': 'm', 'y (released)': 'y',
          'y (applied)': 'y', 'u (held by the plant)': 'u', 'level': 'level',
          'predicted |z|': 'predicted_radius', 'identified |z|': 'identified_radius',
          'period': 'period', 'delay': 'delay'}


def test_the_docs_layout_is_the_generated_one():
    with open(f'{REPO}/docs/foxglove-layout.json', encoding='utf-8') as f:
        assert f.read() == layout_text()


def _leaves(node):
    if isinstance(node, str):
        return [node]
    return _leaves(node['first']) + _leaves(node['second'])


def test_every_series_names_the_field_it_plots():
    lay = foxglove_layout()
    n = 0
    for panel, cfg in lay['configById'].items():
        for p in cfg.get('paths', []):
            topic, i = re.fullmatch(r'(/[\w/]+)\.position\[(\d+)\]', p['value']).groups()
            assert FIELDS[topic][int(i)] == LABELS[p['label']], (panel, p)
            assert p['timestampMethod'] == 'headerStamp'        # problem time
            n += 1
    assert n == 11
    assert sorted(_leaves(lay['layout'])) == sorted(lay['configById'])


@pytest.mark.parametrize('states', [('x', 'v', 'f'), ('xe', 've', 'fa', 'sv', 'svd')])
def test_another_plant_s_layout_follows_its_states(states):
    lay = foxglove_layout(states)
    paths = [p['value'] for p in lay['configById']['Plot!states']['paths']]
    assert paths == [f'{tp.STATE}.position[{k + 1}]' for k in range(len(states))]
    out = {p['label']: p['value'] for p in lay['configById']['Plot!output']['paths']}
    assert out['u (held by the plant)'] == f'{tp.STATE}.position[{len(states) + 1}]'
    json.dumps(lay)
