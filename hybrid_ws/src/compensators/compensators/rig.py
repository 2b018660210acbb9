"""
The test rig's own parts between the computer and the plant: sensor noise, converters, limits.

A real-time hybrid simulation measures the specimen through sensors and commands its actuator
through converters; the benchmark of Silva et al. (2020) models both.  ``--rig SPEC`` puts
them in the loop, each optional:

* ``noise=R1[:R2...]``: white Gaussian noise of RMS ``Ri`` (in the output's own units) on each
  measured output the computer reads; the noise of sample j is
  ``numpy.random.default_rng([seed, j]).standard_normal(outputs) * R``, so any replay of the
  run (the reference simulation, ``hybrid analyze``) draws the same values at the same
  samples, whatever came before;
* ``seed=N``: the noise's seed (default 0);
* ``bits=B``: the analog-digital and digital-analog converters quantise to ``2**-B`` volts
  (round to nearest) each channel that has a volt scale;
* ``saturation=V``: the command the computer sends saturates at +-V volts;
* ``force_limit=F``: the rig's interlock: the run stops (as an overload) once the measured
  force (the output ``force`` names, in its units) exceeds F in magnitude.

The volt scales (volts per unit of the command and of each output; 0: the channel is not
converted) and the force output are the plant's (:data:`SCALES`; otherwise 1 V per unit, no
force output).  ``benchmark`` is the benchmark's set (:data:`BENCHMARK`) for ``rths-benchmark``;
``benchmark,seed=3`` changes one value of it.  The loop with a rig is no longer the exact
linear model: lockstep runs still equal the reference simulation (which has the same parts),
while the z-plane roots are those of the loop without them.
"""

from dataclasses import dataclass
import json
import math

import numpy as np

from .grammar import json_object, key_values, whole_number
from .params import finite_number

__all__ = ['BENCHMARK', 'Rig', 'RigError', 'RIG_HELP', 'parse_rig', 'SCALES']


class RigError(ValueError):
    """A rig specification that cannot be used (one line for the user)."""


RIG_HELP = ("the rig between computer and plant: benchmark (the RTHS benchmark's) or "
            'noise=R1:R2,seed=N,bits=B,saturation=V,force_limit=F (each optional)')

#: per plant: volts per unit of the command and of each output (0: not converted), and the
#: output the force limit reads.  The benchmark carries displacements in mm at 1 V per mm (its
#: reference code works in mm; +-3.8 V is then +-3.8 mm of stroke); its input file gives no
#: volt scale for the force channel, which is therefore not quantised here.
SCALES = {'rths-benchmark': {'command': 1000.0, 'outputs': (1000.0, 0.0), 'force': 'fm'}}

#: the RTHS benchmark's rig (its reference code, F1_input_file.m): band-limited white noise of
#: power 6.25e-14 (displacement, m^2 s) and 1.16e-3 (force, N^2 s) at its sample time 1/4096 s,
#: i.e. RMS sqrt(power * 4096): 1.6e-5 m and 2.18 N (2.18e-3 kN); 18-bit converters
#: (interval 2**-18 V); the command saturates at +-3.8 V.  It states no force limit.
BENCHMARK = {'noise': (math.sqrt(6.25e-14 * 4096), math.sqrt(1.16e-3 * 4096) / 1000.0),
             'bits': 18, 'saturation': 3.8}

_KEYS = ('noise', 'seed', 'bits', 'saturation', 'force_limit')


@dataclass(frozen=True)
class Rig:
    """The rig's parts for one plant (see the module); None: the part is absent."""

    plant: str
    outputs: tuple
    noise: tuple = None
    seed: int = 0
    bits: int = None
    saturation: float = None
    force_limit: float = None

    @property
    def scales(self):
        """(volts per unit of the command, of each output, the force output's index or None)."""
        s = SCALES.get(self.plant)
        if s is None:
            return 1.0, (1.0,) * len(self.outputs), None
        return s['command'], s['outputs'], self.outputs.index(s['force'])

    def measure(self, j, y):
        """Return the outputs ``y`` of sample ``j`` as the computer reads them."""
        y = np.asarray(y, dtype=float)
        if self.noise is not None:
            rng = np.random.default_rng([self.seed, int(j)])
            y = y + rng.standard_normal(y.size) * np.asarray(self.noise)
        if self.bits is not None:
            _, volts, _ = self.scales
            y = np.array([_quantise(v, s, self.bits) for v, s in zip(y, volts)])
        return tuple(float(v) for v in y)

    def command(self, u):
        """Return the command ``u`` as the converter sends it (saturated, quantised)."""
        volts, _, _ = self.scales
        v = float(u) * volts
        if self.saturation is not None:
            v = min(max(v, -self.saturation), self.saturation)
        if self.bits is not None:
            q = 2.0 ** -self.bits
            v = round(v / q) * q
        return v / volts

    def force_exceeded(self, y):
        """Return the measured force if it exceeds the limit, else None."""
        _, _, k = self.scales
        if self.force_limit is None or k is None:
            return None
        f = float(y[k])
        return f if abs(f) > self.force_limit else None

    def to_text(self):
        """Canonical JSON (what the run's parameters and recordings carry)."""
        d = {k: getattr(self, k) for k in _KEYS if getattr(self, k) is not None}
        if 'noise' in d:
            d['noise'] = list(d['noise'])
        return json.dumps(d, sort_keys=True)

    @property
    def spec(self):
        """Return the rig as ``--rig`` takes it."""
        parts = []
        for k in _KEYS:
            v = getattr(self, k)
            if v is None or (k == 'seed' and self.noise is None):
                continue
            parts.append(f'{k}=' + (':'.join(repr(float(r)) for r in v) if k == 'noise'
                                    else repr(v)))
        return ','.join(parts)


def _quantise(v, volts, bits):
    if volts == 0.0:
        return v
    q = 2.0 ** -bits
    return round(v * volts / q) * q / volts


def _number(key, text, lo, hi, integer=False):
    v = finite_number(f'--rig {key}', text, lo, hi, error=RigError)
    if integer and v != int(v):
        raise RigError(f'--rig {key} must be a whole number, got {text!r}')
    return int(v) if integer else v


def _from_pairs(pairs, plant, outputs):
    kw = {}
    for key, text in pairs:
        if key in kw:
            raise RigError(f'--rig gives {key} twice')
        if key == 'noise':
            vals = tuple(_number('noise', t, 0.0, 1e12) for t in str(text).split(':'))
            if len(vals) != len(outputs):
                raise RigError(f'--rig noise needs one RMS per measured output '
                               f'({", ".join(outputs)}), got {len(vals)}')
            kw['noise'] = vals
        elif key == 'seed':
            kw['seed'] = whole_number('--rig seed', text, 0, 2 ** 63 - 1, error=RigError)
        elif key == 'bits':
            kw['bits'] = _number('bits', text, 1, 52, integer=True)
        elif key == 'saturation':
            kw['saturation'] = _number('saturation', text, 1e-12, 1e12)
        elif key == 'force_limit':
            kw['force_limit'] = _number('force_limit', text, 1e-12, 1e12)
        else:
            raise RigError(f'--rig has no part {key!r} (it takes {", ".join(_KEYS)})')
    rig = Rig(plant=plant, outputs=tuple(outputs), **kw)
    if rig.force_limit is not None and rig.scales[2] is None:
        raise RigError(f'--rig force_limit: plant {plant} names no force output')
    return rig


def _noise_list(values):
    """Return a JSON list of RMS values as ``noise``'s text; each must be a JSON number."""
    out = []
    for v in values:
        try:
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise TypeError
            out.append(repr(float(v)))
        except (TypeError, OverflowError):
            raise RigError(f'--rig noise takes numbers (one RMS per measured output), got '
                           f'{json.dumps(v)[:40]}') from None
    return ':'.join(out)


def parse_rig(value, plant, outputs):
    """
    Return the :class:`Rig` that ``value`` describes for a plant, or None for none.

    ``value`` is a :class:`Rig`, ``--rig``'s text (``benchmark[,key=value...]`` or
    ``key=value,...``), its canonical JSON, or None/''; ``plant`` the plant's name and
    ``outputs`` its measured outputs' names.  Raises :class:`RigError` with one line.
    """
    if value is None or value == '':
        return None
    if isinstance(value, Rig):
        return value
    text = str(value).strip()
    if text.startswith('{'):
        d = json_object(text, 'the rig', RigError)
        pairs = [(k, _noise_list(d[k]) if k == 'noise' and isinstance(d[k], list) else d[k])
                 for k in d]
        return _from_pairs(pairs, plant, outputs)
    items = [p.strip() for p in text.split(',')]
    pairs = []
    if items and items[0] == 'benchmark':
        if plant != 'rths-benchmark':
            raise RigError(f"--rig benchmark is the RTHS benchmark's rig; plant {plant} is not "
                           'rths-benchmark (give its parts: noise=,bits=,saturation=)')
        base = dict(BENCHMARK)
        base['noise'] = ':'.join(repr(v) for v in base['noise'])
        if len(items) > 1:
            base.update(key_values(text.split(',', 1)[1], '--rig', RigError))
        pairs = list(base.items())
    else:
        pairs = key_values(text, '--rig', RigError)
    return _from_pairs(pairs, plant, outputs)
