"""
The evaluation criteria J1-J9 of the virtual RTHS benchmark (Silva et al. 2020).

A real-time hybrid simulation (RTHS) is judged on how well the actuator tracks its target and
how close the hybrid structure's response is to the all-numerical one under the same ground
motion.  With ``x_t`` the target displacement of the actuator (the numerical substructure's
first storey), ``x_m`` the measured displacement, ``x_i`` the hybrid response of storey i
(storey 1: ``x_m``; the others from the numerical substructure) and ``r_i`` the all-numerical
reference's, each sampled at the same instants:

* J1 (ms): the tracking delay, the lag k >= 0 (at most :data:`MAX_LAG` samples) that maximises
  the correlation coefficient of ``x_m[k:]`` with ``x_t[:-k]``, times the sample period;
* J2, J3 (%): the tracking error's normalised RMS, ``100 std(x_m - x_t) / std(x_t)``, and its
  normalised peak, ``100 max|x_m - x_t| / max|x_t|``;
* J4, J5 (%): storey 1's error against the reference, normalised RMS and peak;
* J6, J7 (%): storeys 2 and 3, normalised RMS; J8, J9 (%): storeys 2 and 3, normalised peak.

``std`` is the sample standard deviation (mean removed, n - 1), as in the benchmark's own
evaluation.  :func:`criteria` computes them; ``docs/rths-benchmark.md`` states them with their
source.
"""

import numpy as np

__all__ = ['criteria', 'CRITERIA', 'MAX_LAG', 'CriteriaError', 'loop_criteria']

#: the criteria's keys and what each is
CRITERIA = {
    'J1': 'tracking delay by cross-correlation (ms)',
    'J2': 'tracking error, normalised RMS (%)',
    'J3': 'tracking error, normalised peak (%)',
    'J4': 'storey 1 displacement error against the reference, normalised RMS (%)',
    'J5': 'storey 1 displacement error against the reference, normalised peak (%)',
    'J6': 'storey 2 displacement error against the reference, normalised RMS (%)',
    'J7': 'storey 3 displacement error against the reference, normalised RMS (%)',
    'J8': 'storey 2 displacement error against the reference, normalised peak (%)',
    'J9': 'storey 3 displacement error against the reference, normalised peak (%)',
}
#: the largest lag J1 searches (samples), as the benchmark's evaluation does
MAX_LAG = 50


class CriteriaError(ValueError):
    """The signals cannot be scored (lengths differ, too short, or a reference that is zero)."""


def _rms(e, ref):
    s = float(np.std(ref, ddof=1))
    if not s > 0:
        raise CriteriaError('a reference signal is constant: its normalised error is undefined')
    return 100.0 * float(np.std(e, ddof=1)) / s


def _peak(e, ref):
    p = float(np.max(np.abs(ref)))
    if not p > 0:
        raise CriteriaError('a reference signal is zero: its normalised peak is undefined')
    return 100.0 * float(np.max(np.abs(e))) / p


def tracking_delay(target, measured, period, max_lag=MAX_LAG):
    """Return (J1 in ms, the lag in samples): the lag of best correlation, 0..max_lag."""
    n = min(len(target), len(measured))
    best, lag = -np.inf, 0
    for k in range(0, min(max_lag, n - 3) + 1):
        a = measured[k:n]
        b = target[:n - k]
        if np.std(a) == 0 or np.std(b) == 0:
            continue
        r = float(np.corrcoef(a, b)[0, 1])
        if r > best:
            best, lag = r, k
    return 1000.0 * lag * period, lag


def criteria(period, target, measured, reference, storeys=None):
    """
    Return the benchmark's criteria J1-J9 of one run as a dict (``J1`` ... ``J9``).

    Parameters
    ----------
    period : float
        The sample period of the signals (s).
    target, measured : array_like (K,)
        The actuator's target and measured displacement at the samples.
    reference : array_like (K, 3)
        The all-numerical reference's storey displacements at the same samples.
    storeys : array_like (K, 2), optional
        The hybrid response of storeys 2 and 3 (from the numerical substructure); without it
        J6-J9 are None.

    Returns
    -------
    dict
        ``J1`` ... ``J9`` (floats, None where not computable), and ``lag_samples``.

    """
    xt = np.asarray(target, dtype=float)
    xm = np.asarray(measured, dtype=float)
    ref = np.asarray(reference, dtype=float)
    if xt.shape != xm.shape or xt.ndim != 1 or ref.shape[0] != xt.size:
        raise CriteriaError(f'signals of different lengths: target {xt.shape}, measured '
                            f'{xm.shape}, reference {ref.shape}')
    if xt.size < 8:
        raise CriteriaError(f'{xt.size} samples; at least 8 are needed')
    j1, lag = tracking_delay(xt, xm, period)
    out = {'J1': j1, 'J2': _rms(xm - xt, xt), 'J3': _peak(xm - xt, xt),
           'J4': _rms(xm - ref[:, 0], ref[:, 0]), 'J5': _peak(xm - ref[:, 0], ref[:, 0]),
           'J6': None, 'J7': None, 'J8': None, 'J9': None, 'lag_samples': lag}
    if storeys is not None:
        st = np.asarray(storeys, dtype=float)
        if st.shape != (xt.size, 2):
            raise CriteriaError(f'storeys must be ({xt.size}, 2), got {st.shape}')
        out.update(J6=_rms(st[:, 0] - ref[:, 1], ref[:, 1]),
                   J7=_rms(st[:, 1] - ref[:, 2], ref[:, 2]),
                   J8=_peak(st[:, 0] - ref[:, 1], ref[:, 1]),
                   J9=_peak(st[:, 1] - ref[:, 2], ref[:, 2]))
    return out


def loop_criteria(cfg, t, states, m, law_states):
    """
    Return J1-J9 of an excited run of a plant with a ``reference`` (dict, :func:`criteria`).

    ``t`` the sample instants, ``states`` the sampled plant states (K, n), ``m`` the law's
    output (the actuator's target), ``law_states`` the law's state w_j at each sample (K, w).
    The measured displacement is the plant's first output; the hybrid storeys beyond the
    first are the law states the reference names (``law_storeys``).
    """
    from .sim import reference_response
    model = cfg.model
    if model.reference is None:
        raise CriteriaError(f'plant {model.name} has no reference to score against')
    t = np.asarray(t, dtype=float)
    measured = np.asarray(states, dtype=float) @ model.c[0]
    ref = reference_response(cfg, t)
    idx = model.reference['law_storeys']
    storeys = np.asarray(law_states)[:, list(idx)] if len(idx) == 2 else None
    out = criteria(cfg.period, m, measured, ref, storeys)
    out['reference'] = model.reference['description']
    return out
