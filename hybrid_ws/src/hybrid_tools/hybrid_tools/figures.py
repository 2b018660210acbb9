"""Root-locus figures in the style of the paper's Figures 4 to 8."""

import numpy as np

from compensators import LoopConfig, locus

__all__ = ['locus_figure', 'MARKS']

#: samples per cycle annotated along each locus
MARKS = (4, 6, 8, 10, 13, 16, 20, 28, 40, 64, 100)
_COLORS = ('tab:blue', 'tab:red', 'tab:green', 'tab:purple')


def _plt():
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    return plt


def locus_figure(base, mqs, out, n_min=3.0, n_max=1000.0, title=None, plane='both'):
    """Draw the root loci of ``base`` (a LoopConfig) for several M_Q on one sheet.

    Parameters
    ----------
    base : LoopConfig
        Supplies M_alpha, tau/T and the compensator; M_Q and T are swept.
    mqs : sequence of float
        Damping derivatives, one locus each.
    out : str or path
        PNG file to write.
    plane : {'both', 's', 'z'}
    """
    plt = _plt()
    panels = {'both': ('s', 'z'), 's': ('s',), 'z': ('z',)}[plane]
    fig, axes = plt.subplots(1, len(panels), figsize=(6.4 * len(panels), 5.6), squeeze=False)
    n = np.geomspace(n_max, n_min, 600)
    marks = [mk for mk in MARKS if n_min <= mk <= n_max]
    for ci, mq in enumerate(mqs):
        cfg = LoopConfig.make(mq, base.ma, samples_per_cycle=20, tau_over_t=base.tau_over_t,
                              compensator=base.compensator)
        col = _COLORS[ci % len(_COLORS)]
        loc = locus(cfg, np.concatenate([n, marks]))
        npts = n.size
        for ax, pl in zip(axes[0], panels):
            vals = loc.s if pl == 's' else loc.z
            pr = loc.principal
            v = vals[:npts]
            ax.plot(v[pr[:npts]].real, v[pr[:npts]].imag, '.', ms=2.0, color=col,
                    label=f'M_Q = {mq:g}, principal')
            ext = ~pr[:npts] & ~np.isnan(v)
            if ext.any():
                ax.plot(v[ext].real, v[ext].imag, '.', ms=1.2, color=col, alpha=0.35,
                        label=f'M_Q = {mq:g}, extra')
            vm = vals[npts:]
            for i, mk in enumerate(marks):
                for r in vm[i]:
                    if np.isnan(r) or r.imag < -1e-12:
                        continue
                    if pl == 's' and not (-6 <= r.real <= 2 and r.imag <= 9):
                        continue
                    ax.plot(r.real, r.imag, 'o', ms=3, mfc='none', color=col)
                    ax.annotate(str(mk), (r.real, r.imag), fontsize=6, color=col,
                                xytext=(3, 2), textcoords='offset points')
            if pl == 's':
                sc = cfg.continuous_roots()
                ax.plot(sc.real, sc.imag, 'x', ms=8, color=col)
    for ax, pl in zip(axes[0], panels):
        if pl == 's':
            ax.axvline(0.0, color='k', lw=0.8)
            ax.set_xlim(-6, 2)
            ax.set_ylim(0, 9)
            ax.set_xlabel('Re s (1/s)')
            ax.set_ylabel('Im s (rad/s)')
            ax.set_title('s-plane (upper half); numbers: samples/cycle; x: continuous roots')
        else:
            th = np.linspace(0, np.pi, 200)
            ax.plot(np.cos(th), np.sin(th), 'k', lw=0.8)
            ax.axhline(0.0, color='k', lw=0.5)
            ax.set_xlim(-1.6, 1.4)
            ax.set_ylim(0, 1.5)
            ax.set_aspect('equal')
            ax.set_xlabel('Re z')
            ax.set_ylabel('Im z')
            ax.set_title('z-plane (upper half) with the unit circle')
        ax.grid(True, lw=0.3)
        ax.legend(fontsize=7, loc='upper left', markerscale=4)
    c = ', '.join(f'{v:.4g}' for v in base.coeffs)
    fig.suptitle(title or f'Root locus: {base.compensator.spec}, tau/T = {base.tau_over_t:g}, '
                 f'c = [{c}], M_alpha = {base.ma:g}', fontsize=10)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
