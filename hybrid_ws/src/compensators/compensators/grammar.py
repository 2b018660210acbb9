"""
The small grammars a user types values in: ``KEY=VALUE`` lists, JSON objects, whole numbers.

Every ``KEY=VALUE`` form (a compensator's settings, the rig's parts) is split here, so a key
given twice is refused the same way everywhere instead of the last one winning silently; a
JSON object is read with the same rule (Python's ``json`` keeps the last of two equal keys)
and without ``NaN`` or ``Infinity``; a whole number (a seed) is read exactly, never through a
float that rounds two seeds above 2**53 to one.
"""

import json
import math

__all__ = ['json_object', 'key_values', 'whole_number']


def whole_number(label, value, lo, hi, error=ValueError):
    """
    Return ``value`` (an int, or text such as ``'12'`` or ``'1e3'``) as an exact int.

    A float or a float's text is taken only when it is whole and below 2**53 in magnitude
    (where a float is exact); ``error`` with one line otherwise or outside ``lo .. hi``.
    """
    if isinstance(value, bool):
        raise error(f'{label} must be a whole number, got {value!r}')
    v = None
    if isinstance(value, int):
        v = value
    elif isinstance(value, (float, str)):
        text = value.strip() if isinstance(value, str) else None
        if text is not None and len(text) <= 40:
            try:
                v = int(text, 10)
            except ValueError:
                v = None
        if v is None:
            try:
                f = float(value) if text is None or len(text) <= 40 else math.nan
            except ValueError:
                f = math.nan
            if math.isfinite(f) and f.is_integer() and abs(f) <= 2.0 ** 53:
                v = int(f)
            elif math.isfinite(f) and f.is_integer():
                raise error(f'{label} must be a whole number written out in digits (a float '
                            f'rounds above 2**53), got {value!r:.60}')
    if v is None:
        raise error(f'{label} must be a whole number, got {value!r:.60}')
    if not lo <= v <= hi:
        raise error(f'{label} must be in {lo} .. {hi}, got {value!r:.60}')
    return v


def key_values(text, label, error=ValueError, sep=','):
    """
    Return the ``KEY=VALUE`` items of ``text`` (separated by ``sep``) as (key, value) pairs.

    Keys and values are stripped; an item without ``=`` or with an empty key, or a key given
    twice, is ``error`` with one line naming ``label``.
    """
    pairs, seen = [], set()
    for item in text.split(sep):
        key, eq, val = item.partition('=')
        key = key.strip()
        if not eq or not key:
            raise error(f'{label}: expected key=value, got {item.strip()!r:.80}')
        if key in seen:
            raise error(f'{label}: {key!r:.40} is given twice')
        seen.add(key)
        pairs.append((key, val.strip()))
    return pairs


def _refuse_constant(name):
    raise ValueError(f'{name} is not a number here')


def json_object(text, label, error=ValueError):
    """
    Return the JSON object ``text`` as a dict; ``error`` with one line if it is not one.

    A key given twice in any object of it, ``NaN``, ``Infinity`` or anything but an object at
    the top is refused.
    """
    def pairs(items):
        d = {}
        for k, v in items:
            if k in d:
                raise ValueError(f'the key {k!r:.40} is given twice')
            d[k] = v
        return d
    try:
        d = json.loads(text, object_pairs_hook=pairs, parse_constant=_refuse_constant)
    except RecursionError:
        raise error(f'{label}: nested too deeply') from None
    except ValueError as e:
        raise error(f'{label} is not JSON: {" ".join(str(e).split())[:120]}') from None
    if not isinstance(d, dict):
        raise error(f'{label} must be a JSON object, got {type(d).__name__}')
    return d
