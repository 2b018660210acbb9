"""
Independent fine-step simulation of the hybrid loop, written from model.md alone.

It shares no code with ``compensators``: the continuous plant is integrated with
classical RK4 on a fine grid that hits every sample and release instant, with the held
input evaluated as a function of time.  Used to check the exact discrete model.
"""

import math

import numpy as np


def simulate_rk4(mq, ma, period, tau, kind, coeffs, n_samples, mq_hat=0.0, ma_hat=0.0,
                 q0=0.0, alpha0=1.0, substeps=64):
    """Return an (n_samples, 2) array of the (Q, alpha) values the digital side samples."""
    k = tau + period / 2.0
    releases = []            # list of (time, value), in time order
    m_hist = []
    out = []

    def u_of(t, seg_release_count):
        # input law given the releases that have happened by the segment start
        rel = releases[:seg_release_count]
        if not rel:
            val, prev, t_rel = 0.0, 0.0, 0.0
        else:
            t_rel, val = rel[-1]
            prev = rel[-2][1] if len(rel) >= 2 else 0.0
        if kind == 'foh':
            return val + (t - t_rel) * (val - prev) / period
        return val

    def deriv(x, u):
        q, al = x
        if kind == 'miura-iwata':
            return np.array([u, q + k * u])            # x[0] is Q_int
        if kind == 'corrected':
            return np.array([mq_hat * q + ma_hat * al + u, q])
        return np.array([u, q])

    x = np.array([q0, alpha0], dtype=float)
    t = 0.0
    applied = 0                          # how many releases are in effect
    pending = []
    for j in range(n_samples + 1):
        t_s = j * period
        # integrate to t_s, stopping at the release instants strictly before it
        while True:
            stops = [tr for tr, _ in pending if tr < t_s]
            t_next = min(stops) if stops else t_s
            h_total = t_next - t
            if h_total > 0:
                nsub = max(1, int(math.ceil(substeps * h_total / period)))
                h = h_total / nsub
                for i in range(nsub):
                    ta = t + i * h

                    def f(tt, xx):
                        return deriv(xx, u_of(tt, applied))
                    k1 = f(ta, x)
                    k2 = f(ta + h / 2, x + h / 2 * k1)
                    k3 = f(ta + h / 2, x + h / 2 * k2)
                    k4 = f(ta + h, x + h * k3)
                    x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
                t = t_next
            if stops:
                tr = min(stops)
                idx = [p[0] for p in pending].index(tr)
                releases.append(pending.pop(idx))
                applied += 1
                continue
            break
        if j == n_samples:
            break
        # sample (sees the value before a change at this instant)
        u_now = u_of(t_s, applied)
        if kind == 'miura-iwata':
            q_s, a_s = x[0] + k * u_now, x[1]
        else:
            q_s, a_s = x[0], x[1]
        out.append((q_s, a_s))
        if kind == 'input':
            q_in, a_in = q_s + k * u_now, a_s + k * q_s
            m = mq * q_in + ma * a_in
        elif kind == 'corrected':
            m = (mq * q_s + ma * a_s) - (mq_hat * q_s + ma_hat * a_s)
        else:
            m = mq * q_s + ma * a_s
        m_hist.insert(0, m)
        y = sum(c * (m_hist[i] if i < len(m_hist) else 0.0) for i, c in enumerate(coeffs))
        t_rel = (j + tau / period) * period     # problem time of the release (ties exact)
        if tau == 0:
            releases.append((t_rel, y))
            applied += 1
        else:
            pending.append((t_rel, y))
    return np.array(out)
