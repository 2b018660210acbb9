"""
Any linear plant: ``dx/dt = A x + B u``, sampled ``y = C x``, digital law ``m = K y``.

A plant is described by a document (a mapping, as read from YAML or JSON) whose matrix
entries are numbers or arithmetic in the plant's named parameters, so that one document is a
family of plants (the atlas and the advisor vary a parameter over a range)::

    name: sdof-actuator
    parameters: {mass: 1.0, ...}
    states: [x, v, f]          # names of the state entries
    input: command             # the one input u (the held digital output)
    outputs: [x, v]            # names of the sampled outputs (default: every state)
    A: [[0, 1, 0], ['-k/mass', ...], ...]
    B: [0, 0, '1/ta']
    C: [[1, 0, 0], [0, 1, 0]]  # default: identity (outputs are the states)
    K: ['-kn', '-cn']          # the static law m = K y; or
    law: {A: .., B: .., C: .., D: ..}   # a discrete state-space law on the samples; with
                               # continuous: true, a continuous one the tool discretises at T
                               # (zero-order hold of its inputs; needs the document's period)
    natural_frequency: 'sqrt((k + kn)/mass)'   # rad/s: what "samples per cycle" counts
    initial: [0.01, 0, 0]
    limits: {x: 0.25, f: 2.5e5}   # optional: the largest |state| the plant may reach, per
                               # named state in its units (a number or an expression); past
                               # one the run stops as an overload.  A state without one has
                               # the run's overload limit (--overload), which also caps these
    excitation:                # optional: where a known signal g(t) (--excite) enters
      name: ground_acceleration
      unit: m/s^2
      plant: [0, -1, 0]        # E of dx/dt = A x + B u + E g (default zeros)
      law: 0                   # F of m = K y + F g; a discrete law: {B: [...], D: ...}
    reference:                 # optional: the all-numerical system under the excitation
      states: [...]            # (what the RTHS criteria J4-J9 compare with), from rest
      A: ..., E: ..., outputs: [r1, r2, r3], C: ...
      law_storeys: [1, 2]      # the law states that are the hybrid storeys 2, 3, ...

:class:`PlantSpec` is the validated document (canonical JSON text kept, so a recording and a
node carry the very same plant); :meth:`PlantSpec.resolve` gives a :class:`Plant`: the
numbers at one choice of parameters.  :data:`PRESETS` are the built-in documents; ``pitch``
(the paper's loop, parameters ``mq`` and ``ma``) is the default.
"""

import ast
from dataclasses import dataclass
import json
import math
import operator

import numpy as np

from .benchmark import RTHS_BENCHMARK

__all__ = ['Plant', 'PlantError', 'PlantSpec', 'PRESETS', 'PITCH', 'plant_spec', 'RESERVED_NAMES',
           'MAX_PLANT_STATES']


class PlantError(ValueError):
    """A plant document is malformed or gives an unusable plant; the message says which part."""


#: names a state or output may not take (they are fields of the loop's messages)
RESERVED_NAMES = frozenset(('t', 'u', 'y', 'm', 'j', 'seq', 'sample', 'overload', 'held_j',
                            'moment', 'u_now', 't_sample', 'state_seq', 'compensator'))
#: the largest plant (states plus law states) accepted
MAX_PLANT_STATES = 12
#: documents' top-level keys
_KEYS = ('name', 'description', 'source', 'parameters', 'states', 'input', 'outputs', 'A', 'B',
         'C', 'K', 'law', 'natural_frequency', 'period', 'initial', 'allow_unstable',
         'excitation', 'reference', 'limits')
#: keys of a document's ``reference``
_REFERENCE_KEYS = ('description', 'states', 'A', 'E', 'outputs', 'C', 'law_storeys')
#: keys of a document's ``excitation``
_EXCITATION_KEYS = ('name', 'unit', 'plant', 'law')

_BINARY = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul,
           ast.Div: operator.truediv, ast.Pow: operator.pow}
_UNARY = {ast.USub: operator.neg, ast.UAdd: operator.pos}
_FUNCS = {'sqrt': math.sqrt, 'exp': math.exp, 'log': math.log, 'sin': math.sin,
          'cos': math.cos, 'abs': abs}
_CONSTS = {'pi': math.pi}


#: characters a matrix entry's expression may have
MAX_EXPRESSION = 1000


def _expr(text, env, where):
    """Evaluate an arithmetic expression in the parameters (numbers, + - * / **, sqrt, ...)."""
    if isinstance(text, bool):
        raise PlantError(f'{where}: expected a number or an expression, got {text!r}')
    if isinstance(text, (int, float)):
        if not math.isfinite(float(text)):
            raise PlantError(f'{where}: {text!r} is not finite')
        return float(text)
    if not isinstance(text, str):
        raise PlantError(f'{where}: expected a number or an expression, got {text!r}')
    if len(text) > MAX_EXPRESSION:
        raise PlantError(f'{where}: an expression of {len(text)} characters; a matrix entry is '
                         f'at most {MAX_EXPRESSION}')
    try:
        tree = ast.parse(text.strip(), mode='eval')
    except (SyntaxError, RecursionError, MemoryError, ValueError):
        raise PlantError(f'{where}: cannot read expression {text[:60]!r}') from None

    def ev(node):
        if isinstance(node, ast.Expression):
            return ev(node.body)
        if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)) \
                and not isinstance(node.value, bool):
            return float(node.value)
        if isinstance(node, ast.BinOp) and type(node.op) in _BINARY:
            return _BINARY[type(node.op)](ev(node.left), ev(node.right))
        if isinstance(node, ast.UnaryOp) and type(node.op) in _UNARY:
            return _UNARY[type(node.op)](ev(node.operand))
        if isinstance(node, ast.Name):
            if node.id in env:
                return env[node.id]
            if node.id in _CONSTS:
                return _CONSTS[node.id]
            raise PlantError(f'{where}: unknown name {node.id!r} in {text!r} (parameters: '
                             f'{", ".join(sorted(env)) or "none"})')
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) \
                and node.func.id in _FUNCS and len(node.args) == 1 and not node.keywords:
            return _FUNCS[node.func.id](ev(node.args[0]))
        raise PlantError(f'{where}: {text!r} is not plain arithmetic (numbers, parameters, '
                         f'+ - * / **, {", ".join(_FUNCS)})')
    try:
        v = ev(tree)
    except (ZeroDivisionError, OverflowError, ValueError, TypeError) as e:
        if isinstance(e, PlantError):
            raise
        raise PlantError(f'{where}: {text!r} cannot be evaluated ({e})') from None
    except (RecursionError, MemoryError):
        raise PlantError(f'{where}: {text[:60]!r} is nested too deeply to evaluate') from None
    if isinstance(v, complex):
        # a negative number to a fractional power: Python's ** gives a complex number
        raise PlantError(f'{where}: {text!r} is not a real number ({v})')
    if not math.isfinite(v):
        raise PlantError(f'{where}: {text!r} is not finite')
    return float(v)


def _names(doc, key, required=True):
    v = doc.get(key)
    if v is None:
        if required:
            raise PlantError(f'plant {doc.get("name", "?")!r}: {key} (a list of names) is missing')
        return None
    if isinstance(v, str):
        v = [v]
    if not isinstance(v, (list, tuple)) or not v:
        raise PlantError(f'plant: {key} must be a non-empty list of names, got {v!r}')
    out = []
    for name in v:
        if not isinstance(name, str) or not name.isidentifier():
            raise PlantError(f'plant: {key} entry {name!r} is not a name (letters, digits, _)')
        if name in RESERVED_NAMES:
            raise PlantError(f'plant: {key} entry {name!r} is a reserved field name '
                             f'({", ".join(sorted(RESERVED_NAMES))})')
        if name in out:
            raise PlantError(f'plant: {key} names {name!r} twice')
        out.append(name)
    return tuple(out)


def _matrix(v, rows, cols, env, where):
    """Read a rows x cols matrix; a vector is accepted where rows or cols is 1."""
    if not isinstance(v, (list, tuple)):
        raise PlantError(f'{where} must be a list (of rows), got {v!r}')
    if v and all(not isinstance(r, (list, tuple)) for r in v):      # a plain vector
        if rows == 1:
            v = [list(v)]
        elif cols == 1:
            v = [[e] for e in v]
    if len(v) != rows or any(not isinstance(r, (list, tuple)) or len(r) != cols for r in v):
        shape = f'{len(v)} rows' if isinstance(v, (list, tuple)) else '?'
        raise PlantError(f'{where} must be {rows} x {cols}, got {shape} '
                         f'({[len(r) if isinstance(r, (list, tuple)) else 1 for r in v]} '
                         'entries per row)')
    return np.array([[_expr(e, env, f'{where}[{i}][{k}]') for k, e in enumerate(r)]
                     for i, r in enumerate(v)], dtype=float).reshape(rows, cols)


@dataclass(frozen=True)
class Plant:
    """
    A plant and its digital law at one choice of parameters (numbers only).

    Attributes
    ----------
    name : str
    states, outputs : tuple of str
    input : str
    a : ndarray (n, n)
    b : ndarray (n,)
    c : ndarray (p, n)
    k : ndarray (p,)
        The law's direct gains (``D`` of a dynamic law).
    law_a, law_b, law_c : ndarray (w, w), (w, p), (w,)
        A discrete law's state-space matrices (``w = 0``: the static law ``m = K y``):
        ``m_j = law_c . w_j + k . y_j``, ``w_{j+1} = law_a w_j + law_b y_j``.
    wn : float
        The natural frequency samples per cycle count (rad/s).
    period : float or None
        The document's explicit period, if it gives one.
    x0 : ndarray (n,)
    identity_c : bool
        The outputs are the states (``C`` the identity).
    params : dict
    exc_e : ndarray (n,)
        How the excitation enters the analog side (``E``; zeros: it does not).
    exc_law_b : ndarray (w,)
        How it enters a discrete law's state (``B_e``).
    exc_law_d : float
        How it enters the law's output (``F`` of a static law, ``D_e`` of a discrete one).
    excitation : tuple of str
        (name, unit) of the excitation the document declares; () if it declares none.
    limits : tuple of float
        The document's overload limit per state (its ``limits``; ``inf`` where it gives
        none): see :meth:`state_limits`.

    """

    name: str
    states: tuple
    outputs: tuple
    input: str  # noqa: A003 (the document's key)
    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    k: np.ndarray
    law_a: np.ndarray
    law_b: np.ndarray
    law_c: np.ndarray
    wn: float
    period: float
    x0: np.ndarray
    identity_c: bool
    params: dict
    exc_e: np.ndarray = None
    exc_law_b: np.ndarray = None
    exc_law_d: float = 0.0
    excitation: tuple = ()
    law_continuous: tuple = None
    reference: dict = None
    limits: tuple = None

    def state_limits(self, overload):
        """
        Return the overload limit of each state: its document's limit, capped by ``overload``.

        ``overload`` is the run's limit (``RunConfig.overload``, in whatever units the
        plant has); a document's ``limits`` tighten it per state, in that state's units.
        """
        own = self.limits or (math.inf,) * self.n
        return tuple(min(float(overload), lim) for lim in own)

    @staticmethod
    def beyond(x, limits):
        """
        Return the index of the first state of ``x`` beyond its limit (None: all within).

        ``limits`` is :meth:`state_limits`'s; a non-finite value is beyond any limit.
        """
        for i, (v, lim) in enumerate(zip(x, limits)):
            if not abs(v) <= lim:
                return i
        return None

    def at_period(self, period):
        """
        Return the plant with a continuous law discretised at ``period`` (itself otherwise).

        Zero-order hold of the law's inputs over each sample period:
        ``w_{j+1} = exp(A T) w_j + G (B y_j + B_e g_j)``, ``G = int_0^T exp(A s) ds``; its
        output ``m_j = C w_j + D y_j + D_e g_j`` is unchanged.
        """
        if self.law_continuous is None:
            return self
        from dataclasses import replace
        from .linalg import expm
        ac, bc, ec = self.law_continuous
        w = ac.shape[0]
        aug = np.zeros((w * 2, w * 2))
        aug[:w, :w] = ac
        aug[:w, w:] = np.eye(w)
        with np.errstate(over='ignore', invalid='ignore'):
            e = expm(aug[None, :, :] * float(period))[0]
        if not np.all(np.isfinite(e)):
            raise PlantError(f'plant {self.name}: its continuous law grows beyond any number '
                             f'over one period ({float(period):g} s): exp(A T) is not finite')
        ad, gam = e[:w, :w], e[:w, w:]
        return replace(self, law_a=ad, law_b=gam @ bc, exc_law_b=gam @ ec)

    @property
    def excitable(self):
        """Tell whether the document declares an excitation input."""
        return bool(self.excitation)

    @property
    def n(self):
        """Return the number of plant states."""
        return self.a.shape[0]

    @property
    def n_law(self):
        """Return the number of the digital law's own states (0: static law)."""
        return self.law_a.shape[0]

    @property
    def dynamic_law(self):
        """Tell whether the law has states of its own."""
        return self.n_law > 0

    def closed_loop(self):
        """Continuous closed loop A + B K C (the ideal: no sampling, no delay; static law)."""
        return self.a + np.outer(self.b, self.k @ self.c)

    def continuous_roots(self):
        """Roots of the ideal continuous loop, sorted by increasing |s| (complex)."""
        s = np.linalg.eigvals(self.closed_loop()).astype(complex)
        return s[np.lexsort((s.imag, np.abs(s)))]


#: plants built from a document at given parameter values: (text, values) -> Plant
_RESOLVED = {}
#: at most this many are kept (a sweep over a parameter makes one per point)
_RESOLVED_MAX = 512


def _read_only(plant):
    """Make a plant's arrays read-only (it is shared); return it."""
    for v in vars(plant).values():
        if isinstance(v, np.ndarray):
            v.setflags(write=False)
        elif isinstance(v, tuple):
            for x in v:
                if isinstance(x, np.ndarray):
                    x.setflags(write=False)
    return plant


@dataclass(frozen=True)
class PlantSpec:
    """
    A validated plant document: a family of plants over its named parameters.

    Attributes
    ----------
    name : str
    text : str
        Canonical JSON of the document (what a run configuration and a recording carry).
    defaults : tuple of (name, value)
        The parameters' values when not set otherwise, sorted by name.

    """

    name: str
    text: str
    defaults: tuple

    @property
    def doc(self):
        """Return the document as a dict."""
        return json.loads(self.text)

    @property
    def is_pitch(self):
        """Tell whether this is the paper's pitch loop (the preset, unchanged)."""
        return self.text == PITCH.text

    @property
    def parameter_names(self):
        """Names of the document's parameters."""
        return tuple(k for k, _ in self.defaults)

    @property
    def description(self):
        """Return the document's description, '' if it has none."""
        return self.doc.get('description', '')

    def params(self, overrides=None):
        """Return the parameters with ``overrides`` ({name: value}) applied, each checked."""
        env = dict(self.defaults)
        for k, v in dict(overrides or {}).items():
            if k not in env:
                raise PlantError(f'plant {self.name}: no parameter {k!r} (parameters: '
                                 f'{", ".join(env) or "none"})')
            env[k] = _expr(v, {}, f'plant {self.name}: parameter {k}')
        return env

    def resolve(self, overrides=None):
        """
        Return the :class:`Plant` at the given parameter values (:class:`PlantError`).

        A document at given values is built once per process (:data:`_RESOLVED`): every copy
        of a loop (a design, a delay, a rate of a scan) asks for the same plant, and building
        it (expressions, matrices, checks) was most of an analysis' time.  Its arrays are
        read-only, so no caller can change the plant another holds.
        """
        env = self.params(overrides)
        key = (self.text, tuple(sorted((k, repr(v)) for k, v in env.items())))
        got = _RESOLVED.get(key)
        if got is None:
            got = _read_only(_build(self.doc, env))
            if len(_RESOLVED) >= _RESOLVED_MAX:
                _RESOLVED.clear()
            _RESOLVED[key] = got
        return got

    @classmethod
    def from_doc(cls, doc):
        """Validate a document (a mapping) and return the spec; :class:`PlantError` if bad."""
        if isinstance(doc, PlantSpec):
            return doc
        if not isinstance(doc, dict):
            raise PlantError('a plant document must be a mapping of keys, got '
                             f'{type(doc).__name__}')
        unknown = [k for k in doc if k not in _KEYS]
        if unknown:
            raise PlantError(f'plant: unknown key {unknown[0]!r} (allowed: {", ".join(_KEYS)})')
        name = doc.get('name')
        if not isinstance(name, str) or not name.strip():
            raise PlantError('plant: name (text) is missing')
        params = doc.get('parameters') or {}
        if not isinstance(params, dict):
            raise PlantError(f'plant {name}: parameters must be a mapping name: value')
        defaults = []
        for k, v in params.items():
            if not isinstance(k, str) or not k.isidentifier() or k in _FUNCS or k in _CONSTS:
                raise PlantError(f'plant {name}: parameter name {k!r} is not usable')
            defaults.append((k, _expr(v, {}, f'plant {name}: parameter {k}')))
        defaults.sort()
        clean = {k: doc[k] for k in _KEYS if k in doc}
        clean['parameters'] = dict(defaults)
        try:
            text = json.dumps(clean, sort_keys=True, separators=(',', ':'))
        except (TypeError, ValueError) as e:
            raise PlantError(f'plant {name}: the document holds a value that is not plain data '
                             f'({e})') from None
        spec = cls(name=name.strip(), text=text, defaults=tuple(defaults))
        spec.resolve()                               # the defaults must give a usable plant
        return spec

    @classmethod
    def from_text(cls, text):
        """Inverse of :attr:`text` (JSON)."""
        def unique(pairs):
            out = {}
            for k, v in pairs:
                if k in out:
                    raise PlantError(f'plant document gives key {str(k)[:60]!r} twice')
                out[k] = v
            return out
        try:
            doc = json.loads(text, object_pairs_hook=unique)
        except (TypeError, ValueError) as e:
            if isinstance(e, PlantError):
                raise
            raise PlantError(f'plant document is not valid JSON ({e})') from None
        return cls.from_doc(doc)


def _build(doc, env):
    name = doc['name']
    states = _names(doc, 'states')
    n = len(states)
    inp = doc.get('input')
    if isinstance(inp, list):
        if len(inp) != 1:
            raise PlantError(f'plant {name}: one input is supported (the held digital output), '
                             f'got {len(inp)}')
        inp = inp[0]
    if not isinstance(inp, str) or not inp.isidentifier():
        raise PlantError(f'plant {name}: input (the name of the one input) is missing or bad')
    outputs = _names(doc, 'outputs', required=False)
    for key in ('A', 'B'):
        if key not in doc:
            raise PlantError(f'plant {name}: {key} is missing')
    a = _matrix(doc['A'], n, n, env, f'plant {name}: A')
    b = _matrix(doc['B'], n, 1, env, f'plant {name}: B')[:, 0]
    if 'C' in doc:
        p = len(outputs) if outputs else None
        cv = doc['C']
        if p is None:
            p = len(cv) if isinstance(cv, (list, tuple)) and cv and isinstance(
                cv[0], (list, tuple)) else 1
        c = _matrix(cv, p, n, env, f'plant {name}: C')
        if outputs is None:
            raise PlantError(f'plant {name}: with C, outputs (their names) must be given')
    else:
        if outputs is not None and outputs != states:
            raise PlantError(f'plant {name}: outputs differ from the states, so C must be given')
        c = np.eye(n)
        outputs = states
    p = c.shape[0]
    law = doc.get('law')
    if law is not None and 'K' in doc:
        raise PlantError(f'plant {name}: give either K (a static law) or law (a discrete one)')
    if law is None:
        if 'K' not in doc:
            raise PlantError(f'plant {name}: the digital law is missing (K, or law: A, B, C, D)')
        k = _matrix(doc['K'], 1, p, env, f'plant {name}: K')[0]
        la, lb, lc = np.zeros((0, 0)), np.zeros((0, p)), np.zeros(0)
    else:
        if not isinstance(law, dict) or set(law) - {'A', 'B', 'C', 'D', 'continuous'} or \
                'A' not in law:
            raise PlantError(f'plant {name}: law must be a mapping with A, B, C, D (and '
                             'continuous: true for a continuous one)')
        if not isinstance(law.get('continuous', False), bool):
            raise PlantError(f'plant {name}: law continuous must be true or false')
        la_raw = law['A']
        w = len(la_raw) if isinstance(la_raw, (list, tuple)) else 0
        if w < 1:
            raise PlantError(f'plant {name}: law A must be a square matrix with at least one row')
        la = _matrix(la_raw, w, w, env, f'plant {name}: law A')
        lb = _matrix(law.get('B', []), w, p, env, f'plant {name}: law B')
        lc = _matrix(law.get('C', []), 1, w, env, f'plant {name}: law C')[0]
        k = _matrix(law.get('D', [0.0] * p), 1, p, env, f'plant {name}: law D')[0]
    if n + la.shape[0] > MAX_PLANT_STATES:
        raise PlantError(f"plant {name}: {n + la.shape[0]} states with the law's; at most "
                         f'{MAX_PLANT_STATES}')
    if 'initial' in doc:
        x0 = _matrix(doc['initial'], n, 1, env, f'plant {name}: initial')[:, 0]
    else:
        raise PlantError(f'plant {name}: initial (the initial state, {n} numbers) is missing')
    period = None
    if 'period' in doc and doc['period'] is None:
        raise PlantError(f'plant {name}: period: is empty; give the sample period (s) or '
                         'leave the key out')
    if doc.get('period') is not None:
        from .params import param
        period = _expr(doc['period'], env, f'plant {name}: period')
        lo, hi = param('period').lo, param('period').hi
        if not lo <= period <= hi:
            raise PlantError(f'plant {name}: period must be in {lo:g} .. {hi:g} s (the range '
                             f'of every sample period), got {period!r}')
    allow = doc.get('allow_unstable', False)
    if not isinstance(allow, bool):
        raise PlantError(f'plant {name}: allow_unstable must be true or false')
    cl = a + np.outer(b, k @ c)
    s = np.linalg.eigvals(cl)
    if la.shape[0] == 0 and not allow:
        worst = float(np.max(s.real))
        scale = max(1.0, float(np.max(np.abs(s))))
        if worst > 1e-9 * scale:
            raise PlantError(f'plant {name}: the continuous loop A + B K C is unstable (a root '
                             f'with real part {worst:.4g} 1/s); set allow_unstable: true if '
                             'that is intended')
    if doc.get('natural_frequency') is not None:
        wn = _expr(doc['natural_frequency'], env, f'plant {name}: natural_frequency')
    elif period is not None:
        # the slowest oscillatory root of the continuous loop (else the slowest nonzero one)
        osc = np.abs(s[np.abs(s.imag) > 1e-12])
        nonzero = np.abs(s[np.abs(s) > 0])
        if osc.size:
            wn = float(np.min(osc))
        else:
            wn = float(np.min(nonzero)) if nonzero.size else 0.0
    else:
        raise PlantError(f'plant {name}: natural_frequency (rad/s, what samples per cycle count) '
                         'or an explicit period must be given')
    if not wn > 0:
        raise PlantError(f'plant {name}: natural_frequency must be > 0, got {wn!r}')
    exc = _excitation(doc, env, n, la.shape[0])
    cont = None
    if law is not None and law.get('continuous', False):
        if period is None:
            raise PlantError(f"plant {name}: a continuous law needs the document's period "
                             '(the default it is discretised at)')
        cont = (la, lb, exc[1])
    plant = Plant(name=name, states=states, outputs=outputs, input=inp, a=a, b=b, c=c, k=k,
                  law_a=la, law_b=lb, law_c=lc, wn=float(wn), period=period, x0=x0,
                  identity_c=bool(c.shape == (n, n) and np.array_equal(c, np.eye(n))),
                  params=dict(env), exc_e=exc[0], exc_law_b=exc[1], exc_law_d=exc[2],
                  excitation=exc[3], law_continuous=cont,
                  reference=_reference(doc, env, exc[3], la.shape[0]),
                  limits=_limits(doc, env, states))
    return plant.at_period(period) if cont is not None else plant


def _limits(doc, env, states):
    """Read a document's ``limits`` ({state: limit > 0}): one per state, ``inf`` if none."""
    name = doc['name']
    lim = doc.get('limits')
    if lim is None:
        if 'limits' in doc:
            raise PlantError(f'plant {name}: limits: is empty; give state limits (e.g. '
                             f'{{{states[0]}: 0.5}}) or leave the key out')
        return (math.inf,) * len(states)
    if not isinstance(lim, dict) or not lim:
        raise PlantError(f'plant {name}: limits must be a mapping of state names to their '
                         f'largest magnitude, e.g. {{{states[0]}: 0.5}}, got {str(lim)[:60]!r}')
    out = dict.fromkeys(states, math.inf)
    for key, v in lim.items():
        if key not in out:
            raise PlantError(f'plant {name}: limits: {str(key)[:60]!r} is not a state '
                             f'(states: {", ".join(states)})')
        v = _expr(v, env, f'plant {name}: limits {key}')
        if not v > 0:
            raise PlantError(f'plant {name}: limits {key} must be > 0, got {v!r}')
        out[key] = v
    return tuple(out[k] for k in states)


def _reference(doc, env, excitation, w):
    """Read a document's ``reference`` (None without one); it needs an excitation."""
    name = doc['name']
    ref = doc.get('reference')
    if ref is None:
        return None
    if not isinstance(ref, dict):
        raise PlantError(f'plant {name}: reference must be a mapping '
                         f'({", ".join(_REFERENCE_KEYS)})')
    unknown = [k for k in ref if k not in _REFERENCE_KEYS]
    if unknown:
        raise PlantError(f'plant {name}: reference: unknown key {unknown[0]!r} (allowed: '
                         f'{", ".join(_REFERENCE_KEYS)})')
    if not excitation:
        raise PlantError(f'plant {name}: a reference is driven by the excitation; declare '
                         'excitation: too')
    states = _names(ref, 'states')
    outputs = _names(ref, 'outputs')
    nr, q = len(states), len(outputs)
    for key in ('A', 'E', 'C'):
        if key not in ref:
            raise PlantError(f'plant {name}: reference {key} is missing')
    a = _matrix(ref['A'], nr, nr, env, f'plant {name}: reference A')
    e = _matrix(ref['E'], nr, 1, env, f'plant {name}: reference E')[:, 0]
    c = _matrix(ref['C'], q, nr, env, f'plant {name}: reference C')
    storeys = ref.get('law_storeys', [])
    if not isinstance(storeys, list) or any(
            not isinstance(i, int) or isinstance(i, bool) or not 0 <= i < w for i in storeys):
        raise PlantError(f'plant {name}: reference law_storeys must be indices of law states '
                         f'(0..{w - 1})')
    if np.max(np.linalg.eigvals(a).real) >= 0:
        raise PlantError(f'plant {name}: the reference system is not stable')
    return {'states': states, 'outputs': outputs, 'a': a, 'e': e, 'c': c,
            'law_storeys': tuple(storeys), 'description': str(ref.get('description', ''))}


def _excitation(doc, env, n, w):
    """Read a document's ``excitation``: (E (n,), B_e (w,), D_e, (name, unit))."""
    name = doc['name']
    ex = doc.get('excitation')
    if ex is None:
        return np.zeros(n), np.zeros(w), 0.0, ()
    if not isinstance(ex, dict):
        raise PlantError(f'plant {name}: excitation must be a mapping (name, unit, plant, law)')
    unknown = [k for k in ex if k not in _EXCITATION_KEYS]
    if unknown:
        raise PlantError(f'plant {name}: excitation: unknown key {unknown[0]!r} (allowed: '
                         f'{", ".join(_EXCITATION_KEYS)})')
    label = ex.get('name', 'excitation')
    unit = ex.get('unit', '')
    if not isinstance(label, str) or not label.isidentifier() or not isinstance(unit, str):
        raise PlantError(f'plant {name}: excitation name must be a name (letters, digits, _) '
                         'and unit text')
    e = (_matrix(ex['plant'], n, 1, env, f'plant {name}: excitation plant')[:, 0]
         if 'plant' in ex else np.zeros(n))
    law = ex.get('law', 0.0)
    if isinstance(law, dict):
        if set(law) - {'B', 'D'}:
            raise PlantError(f'plant {name}: excitation law must be a number (a static law) or '
                             '{B: [...], D: ...} (a discrete law)')
        if w == 0 and 'B' in law:
            raise PlantError(f'plant {name}: excitation law B is for a discrete law; this law '
                             'is static (give a number)')
        lb = (_matrix(law['B'], w, 1, env, f'plant {name}: excitation law B')[:, 0]
              if 'B' in law else np.zeros(w))
        d = _expr(law.get('D', 0.0), env, f'plant {name}: excitation law D')
    else:
        lb = np.zeros(w)
        d = _expr(law, env, f'plant {name}: excitation law')
    if not np.any(e) and not np.any(lb) and d == 0.0:
        raise PlantError(f'plant {name}: excitation enters nowhere (plant, law all zero)')
    return e, lb, float(d), (label, unit)


# ---- presets ---------------------------------------------------------------------------------
_PITCH_DOC = {
    'name': 'pitch',
    'description': 'short-period pitch of an aircraft (the paper): dQ/dt = moment, '
                   'dalpha/dt = Q; the digital computer computes the moment M_Q Q + M_alpha '
                   'alpha',
    'source': 'the paper (shared/reference/model.md)',
    'parameters': {'mq': -1.0, 'ma': -1.0},
    'states': ['Q', 'alpha'], 'input': 'moment',
    'A': [[0, 0], [1, 0]], 'B': [1, 0], 'K': ['mq', 'ma'],
    'natural_frequency': 'sqrt(-ma)', 'initial': [0, 1],
}

_SDOF_DOC = {
    'name': 'sdof-actuator',
    'description': 'real-time hybrid test of a single-storey frame: the physical specimen '
                   '(mass, damping and stiffness) is driven through a servo-hydraulic actuator '
                   'with a first-order lag; the digital computer computes the restoring force of '
                   'the numerical substructure (a stiffness and a damper) from the measured '
                   'displacement and velocity',
    'source': 'mass 1 000 kg, a 2 Hz specimen with 2 % damping, a numerical substructure as '
              'stiff as the specimen whose damper gives the whole frame 5 % of critical, an '
              'actuator time constant of 5 ms: the orders of magnitude of the RTHS benchmark '
              'of Silva et al. (2020) and of Horiuchi et al. (1999)',
    'parameters': {'mass': 1000.0, 'ks': '1000*(2*pi*2)**2', 'zeta_s': 0.02,
                   'kn': '1000*(2*pi*2)**2', 'zeta_n': 0.05, 'ta': 0.005},
    'states': ['x', 'v', 'f'], 'input': 'command', 'outputs': ['x', 'v'],
    'A': [[0, 1, 0],
          ['-ks/mass', '-2*zeta_s*sqrt(ks*mass)/mass', '1/mass'],
          [0, 0, '-1/ta']],
    'B': [0, 0, '1/ta'],
    'C': [[1, 0, 0], [0, 1, 0]],
    'K': ['-kn', '-2*zeta_n*sqrt((ks + kn)*mass)'],
    'natural_frequency': 'sqrt((ks + kn)/mass)', 'initial': [0.01, 0, 0],
    # the actuator's stroke (+-250 mm, a large servo-hydraulic actuator's) and force rating
    # (250 kN, six times the specimen's restoring force at full stroke); the velocity follows
    # the stroke at the frame's frequencies and keeps the run's overload limit
    'limits': {'x': 0.25, 'f': 2.5e5},
    # the ground acceleration acts on the specimen's mass: -mass a_g on its storey
    'excitation': {'name': 'ground_acceleration', 'unit': 'm/s^2', 'plant': [0, -1, 0]},
}

_TWO_STOREY_DOC = {
    'name': 'two-storey',
    'description': 'two-storey shear frame (two degrees of freedom, two modes) split for a '
                   'partitioned co-simulation: the analog side integrates both storeys, and the '
                   "force of the upper storey's spring and damper on the ground storey is "
                   'computed by the digital computer from the sampled states',
    'source': '10 t per floor, storey stiffness 10 MN/m (a first mode near 3 Hz), 2 % '
              'damping: a small steel frame of the kind tested in shake-table and RTHS work',
    'parameters': {'m1': 1.0e4, 'm2': 1.0e4, 'k1': 1.0e7, 'k2': 1.0e7, 'c1': 2.0e4,
                   'c2': 2.0e4},
    'states': ['x1', 'v1', 'x2', 'v2'], 'input': 'force',
    'A': [[0, 1, 0, 0],
          ['-k1/m1', '-c1/m1', 0, 0],
          [0, 0, 0, 1],
          ['k2/m2', 'c2/m2', '-k2/m2', '-c2/m2']],
    'B': [0, '1/m1', 0, 0],
    'K': ['-k2', '-c2', 'k2', 'c2'],
    # the first undamped mode
    'natural_frequency': 'sqrt(((k1 + k2)/m1 + k2/m2)/2 '
                         '- sqrt((((k1 + k2)/m1 - k2/m2)/2)**2 + k2*k2/(m1*m2)))',
    'initial': [0.01, 0, 0.016, 0],
    # 5 % drift of 3 m storeys per storey (the collapse-prevention drift of steel moment
    # frames): 0.15 m at the first floor, 0.3 m at the second
    'limits': {'x1': 0.15, 'x2': 0.3},
}

_MOTOR_DOC = {
    'name': 'motor-load',
    'description': 'DC motor driving a load through a flexible shaft under digital PD position '
                   'control from the motor encoder (collocated): states motor angle and speed, '
                   'load angle and speed; the input is the motor torque command',
    'source': 'motor inertia 2e-4 kg m^2, load inertia 1e-3 kg m^2, shaft stiffness 5 N m/rad '
              '(a 28 Hz shaft resonance), viscous friction 1e-4 N m s: a small servo test bench '
              'of the kind used in motion-control courses',
    'parameters': {'jm': 2.0e-4, 'jl': 1.0e-3, 'ks': 5.0, 'bm': 1.0e-4, 'bl': 1.0e-4,
                   'kp': 0.05, 'kd': 0.004},
    'states': ['thm', 'wm', 'thl', 'wl'], 'input': 'torque', 'outputs': ['thm', 'wm'],
    'A': [[0, 1, 0, 0],
          ['-ks/jm', '-bm/jm', 'ks/jm', 0],
          [0, 0, 0, 1],
          ['ks/jl', 0, '-ks/jl', '-bl/jl']],
    'B': [0, '1/jm', 0, 0],
    'C': [[1, 0, 0, 0], [0, 1, 0, 0]],
    'K': ['-kp', '-kd'],
    'natural_frequency': 'sqrt(kp/(jm + jl))', 'initial': [0.1, 0, 0.1, 0],
}

PITCH = PlantSpec.from_doc(_PITCH_DOC)
#: built-in plants by name (pitch first: the default)
PRESETS = {spec.name: spec for spec in (PITCH, PlantSpec.from_doc(_SDOF_DOC),
                                        PlantSpec.from_doc(_TWO_STOREY_DOC),
                                        PlantSpec.from_doc(_MOTOR_DOC),
                                        PlantSpec.from_doc(RTHS_BENCHMARK))}


def plant_spec(value):
    """Return the :class:`PlantSpec` of a preset name, a document, canonical text or a spec."""
    if value is None or value == '' or value == 'pitch':
        return PITCH
    if isinstance(value, PlantSpec):
        return value
    if isinstance(value, dict):
        return PlantSpec.from_doc(value)
    if isinstance(value, str):
        v = value.strip()
        if v.startswith('{'):
            return PlantSpec.from_text(v)
        if v in PRESETS:
            return PRESETS[v]
        raise PlantError(f'unknown plant {value!r}; presets: {", ".join(PRESETS)} (or a YAML '
                         'file)')
    raise PlantError(f'plant must be a preset name or a document, got {value!r}')
