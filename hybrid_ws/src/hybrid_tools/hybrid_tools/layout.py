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
                                          'hardwareIdFilter': '', 'sortByLevel': True,
                                          'foxglovePanelTitle': 'diagnostics',
                                          'lichtblickPanelTitle': 'diagnostics'},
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


#: the problem-time column of each topic's rows in a recording (what the header stamp holds)
_TIME = {tp.STATE: 't', tp.OUTPUT: 't_sample', tp.APPLIED: 't_applied', tp.GUARD_STATUS: 't'}


def _leaves(node):
    return [node] if isinstance(node, str) else _leaves(node['first']) + _leaves(node['second'])


def layout_preview(rec, path, layout=None):
    """
    Draw the layout's panels from a recording ``rec`` into the PNG ``path``.

    Each Plot panel's series are the recorded fields its paths name, against problem time; the
    diagnostics panel lists the last status of each node.  It is what the layout shows of the
    run in a viewer, drawn here (not a screenshot of one).  Returns how many series had data.
    """
    from .figures import _plt, _save
    lay = layout if layout is not None else foxglove_layout(rec.config.loop.model.states)
    data = {tp.STATE: rec.state, tp.OUTPUT: rec.output, tp.APPLIED: rec.applied,
            tp.GUARD_STATUS: rec.guard}
    fields = {tp.STATE: tp.state_fields(rec.config.loop.model.states),
              tp.OUTPUT: tp.output_fields(rec.config.loop.model.states),
              tp.APPLIED: tp.APPLIED_FIELDS, tp.GUARD_STATUS: tp.GUARD_FIELDS}
    plt = _plt()
    ids = _leaves(lay['layout'])
    drawn = 0
    fig, axes = plt.subplots(len(ids), 1, figsize=(9, 2.1 * len(ids)), squeeze=False)
    for ax, pid in zip(axes[:, 0], ids):
        cfg = lay['configById'][pid]
        ax.set_title(cfg.get('foxglovePanelTitle', pid), fontsize=9, loc='left')
        if pid.startswith('DiagnosticSummary'):
            ax.axis('off')
            last = {}
            for d in rec.diagnostics:
                last[d['name']] = d
            rows = [f'{n}: {("OK", "WARN", "ERROR", "STALE")[min(int(d.get("level", 0)), 3)]} '
                    f'{d.get("message", "")[:70]}' for n, d in sorted(last.items())]
            ax.text(0.0, 1.0, '\n'.join(rows) or '(no diagnostics recorded)', va='top',
                    family='monospace', fontsize=7, transform=ax.transAxes)
            continue
        for p in cfg['paths']:
            topic, index = p['value'].split('.position[')
            d = data.get(topic)
            if not d or not d[_TIME[topic]].size:
                continue
            name = fields[topic][int(index.rstrip(']'))]
            ax.plot(d[_TIME[topic]], d[name], color=p['color'], lw=0.9, label=p['label'])
            drawn += 1
        if ax.lines:
            ax.legend(fontsize=7, loc='upper left')
        else:
            ax.text(0.5, 0.5, '(not in this recording)', ha='center', va='center',
                    transform=ax.transAxes, fontsize=8)
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel('problem time (s)')
    fig.suptitle('docs/foxglove-layout.json, its panels drawn from a recording '
                 '(what a viewer shows; not a screenshot)', fontsize=9)
    fig.tight_layout()
    _save(fig, path, 110)
    return drawn
