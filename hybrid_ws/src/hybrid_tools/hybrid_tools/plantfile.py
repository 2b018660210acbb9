"""
Reading ``--plant``: a preset name or a YAML plant document (one line and exit 2 if bad).

The document's keys and their meaning are in :mod:`compensators.plant`; this module only
finds and reads the file, and turns every problem into a :class:`UsageError`.
"""

import os

from compensators.plant import _EXCITATION_KEYS, _KEYS, _REFERENCE_KEYS
from compensators.plant import PlantError, PlantSpec, PRESETS
import yaml

from .errors import UsageError
from .yamlfile import load_yaml, YamlRefused

__all__ = ['document_yaml', 'load_plant', 'parse_sets', 'MAX_PLANT_FILE_BYTES']

#: a plant document is a few lines; anything much larger is not one
MAX_PLANT_FILE_BYTES = 1_000_000


def load_plant(value, option='--plant'):
    """Return the :class:`PlantSpec` a preset name or a YAML file names."""
    if value is None or value in PRESETS:
        return PRESETS['pitch' if value is None else value]
    looks_like_file = os.sep in value or value.endswith(('.yaml', '.yml', '.json'))
    if not looks_like_file and not os.path.exists(value):
        raise UsageError(f'{option}: unknown plant {value!r}; presets: {", ".join(PRESETS)} '
                         '(or the path of a YAML plant file)')
    if not os.path.isfile(value):
        if os.path.lexists(value):
            raise UsageError(f'{option}: {value!r} is not a regular file (a plant file is a '
                             'YAML document)')
        raise UsageError(f'{option}: no plant file {value!r}')
    try:
        if os.path.getsize(value) > MAX_PLANT_FILE_BYTES:
            raise UsageError(f'{option}: {value} is larger than a plant document can be '
                             f'({MAX_PLANT_FILE_BYTES} bytes)')
        with open(value, encoding='utf-8') as fh:
            doc = load_yaml(fh.read(MAX_PLANT_FILE_BYTES + 1))
    except OSError as e:
        raise UsageError(f'{option}: cannot read {value}: {e.strerror}') from None
    except UnicodeDecodeError:
        raise UsageError(f'{option}: {value} is not a text file') from None
    except YamlRefused as e:
        raise UsageError(f'{option}: {value} is not a plant document: {e}') from None
    try:
        return PlantSpec.from_doc(doc)
    except PlantError as e:
        raise UsageError(f'{option} {value}: {e}') from None


def document_yaml(spec):
    """
    Return a plant as the YAML document ``--plant FILE`` reads back as the same plant.

    The document is the spec's canonical one (its parameters as numbers, its entries as
    written), its keys in the order :mod:`compensators.plant` lists them; the matrices' rows
    in flow style, one row a line.
    """
    doc = spec.doc
    for key, order in (('excitation', _EXCITATION_KEYS), ('reference', _REFERENCE_KEYS)):
        if isinstance(doc.get(key), dict):
            doc[key] = {k: doc[key][k] for k in order if k in doc[key]}
    if isinstance(doc.get('law'), dict):
        doc['law'] = {k: doc['law'][k] for k in ('continuous', 'A', 'B', 'C', 'D')
                      if k in doc['law']}
    doc = {k: doc[k] for k in _KEYS if k in doc}
    return yaml.safe_dump(doc, sort_keys=False, default_flow_style=None, width=99,
                          allow_unicode=True)


def parse_sets(items, option='--set'):
    """Return {name: value} from ``NAME=VALUE`` texts (numbers; a later one wins)."""
    out = {}
    for item in items or ():
        name, sep, text = item.partition('=')
        name = name.strip()
        if not sep or not name:
            raise UsageError(f'{option} takes NAME=VALUE, got {item!r}')
        try:
            v = float(text)
        except ValueError:
            raise UsageError(f'{option} {name}: {text!r} is not a number') from None
        if v != v or v in (float('inf'), float('-inf')):
            raise UsageError(f'{option} {name}: must be finite, got {text!r}')
        out[name] = v                   # the last one wins, as for any option
    return out
