"""
A Foxglove (and Lichtblick) layout for watching a run: ``docs/foxglove-layout.json``.

Built from the topics' field layouts (:mod:`hybrid_common.topics`), so its message paths
always name the fields they plot: every topic is a JointState whose ``position[i]`` is field
i.  Series are plotted against the header stamp, which is problem time.  Panels: the plant's
states; the computed m, the held output y and the applied output; the guard's level with the
predicted and identified largest |z|; the realised period and delay the guard sees; the
diagnostics table.
"""

import json

from hybrid_common import topics as tp

__all__ = ['foxglove_layout', 'layout_text']

_COLOURS = ('#4e98e2', '#f5774d', '#a0d468', '#ed5565', '#ac92ec', '#ffce54')


def _plot(title, series):
    """Return a Plot panel of (topic, fields, field name, label) series against problem time."""
    paths = []
    for i, (topic, fields, name, label) in enumerate(series):
        paths.append({'value': f'{topic}.position[{fields.index(name)}]', 'enabled': True,
                      'timestampMethod': 'headerStamp', 'label': label,
                      'color': _COLOURS[i % len(_COLOURS)]})
    return {'foxglovePanelTitle': title, 'lichtblickPanelTitle': title, 'paths': paths,
            'showXAxisLabels': True, 'showYAxisLabels': True, 'showLegend': True,
            'legendDisplay': 'floating', 'showPlotValuesInLegend': True, 'isSynced': True,
            'xAxisVal': 'timestamp', 'followingViewWidth': 10}


def foxglove_layout(states=tp.PITCH_STATES):
    """Return the layout (a dict) for a plant with the named states (default: pitch)."""
    sf, of = tp.state_fields(states), tp.output_fields(states)
    g, ap = tp.GUARD_FIELDS, tp.APPLIED_FIELDS
    panels = {
        'Plot!states': _plot('plant states (problem time)',
                             [(tp.STATE, sf, s, s) for s in states]),
        'Plot!output': _plot('computed m, released y, applied y',
                             [(tp.OUTPUT, of, 'm', 'm (computed)'),
                              (tp.OUTPUT, of, 'y', 'y (released)'),
                              (tp.APPLIED, ap, 'y', 'y (applied)'),
                              (tp.STATE, sf, 'u', 'u (held by the plant)')]),
        'Plot!guard': _plot('guard: level (0 OK, 1 WARN, 2 ALARM) and largest |z|',
                            [(tp.GUARD_STATUS, g, 'level', 'level'),
                             (tp.GUARD_STATUS, g, 'predicted_radius', 'predicted |z|'),
                             (tp.GUARD_STATUS, g, 'identified_radius', 'identified |z|')]),
        'Plot!timing': _plot('realised period and delay (s)',
                             [(tp.GUARD_STATUS, g, 'period', 'period'),
                              (tp.GUARD_STATUS, g, 'delay', 'delay')]),
        'DiagnosticSummary!diagnostics': {'topicToRender': tp.DIAGNOSTICS, 'pinnedIds': [],
                                          'hardwareIdFilter': '', 'sortByLevel': True},
    }
    layout = {'direction': 'row', 'splitPercentage': 55,
              'first': {'direction': 'column', 'first': 'Plot!states',
                        'second': 'Plot!output', 'splitPercentage': 50},
              'second': {'direction': 'column', 'first': 'Plot!guard', 'splitPercentage': 34,
                         'second': {'direction': 'column', 'first': 'Plot!timing',
                                    'second': 'DiagnosticSummary!diagnostics',
                                    'splitPercentage': 50}}}
    return {'configById': panels, 'globalVariables': {}, 'userNodes': {},
            'playbackConfig': {'speed': 1}, 'layout': layout}


def layout_text(states=tp.PITCH_STATES):
    """Return the layout as the JSON text ``docs/foxglove-layout.json`` holds."""
    return json.dumps(foxglove_layout(states), indent=2, sort_keys=True) + '\n'
