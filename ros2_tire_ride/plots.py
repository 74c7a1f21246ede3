"""Figures of the thesis and the ``plot``, ``compare`` and ``shapes`` subcommands of ``tire-ride``.

Design
------
Every figure has a *pure* data function (``*_data``) returning a
:class:`FigureData`: panels of :class:`Line` objects holding the arrays that
are drawn (``x``, ``y``), the axis labels with their units and the titles.
One generic renderer, :func:`render` (matplotlib, Agg canvas, no pyplot state),
turns any :class:`FigureData` into a PNG (or SVG/PDF).  Tests check the data,
not pixels; ``tire-ride plot NAME --json`` prints the same data.

Figures (``tire-ride plot NAME --out FILE.png``)
------------------------------------------------
``ring-bifurcation``
    Center-fixed ring, natural frequencies of harmonics n = 0..10 vs
    omega_bar in the rotating (Figs. 2.2, 2.3) and non-rotating frame
    (Figs. 2.4, 2.5), from :func:`ros2_tire_ride.model.ring.ring_frequencies`;
    one line per (n, branch, wave direction), split at 2000 rad/s (by the
    value at omega_bar = 0) as in the thesis.
``galerkin-convergence``
    Galerkin natural frequencies vs the number of admissible functions
    N_hat = 2n + 1, normalised by the exact solution (Figs. 4.2-4.5; the
    thesis normalises by n = 5, ``--reference last``).  At omega_bar > 0 the
    default reference is the exact solution with the *consistent* axial jump
    (the limit of the Galerkin discretization, see
    :mod:`ros2_tire_ride.model.exact`, correction 3).
``campbell``
    Hybrid natural frequencies (first 11 modes) vs omega_bar (Fig. 5.2), by
    ``--method galerkin|exact|fem``; Table 5.1 as markers for the thesis
    parameters.
``method-comparison``
    Fig. 5.3 done right: Galerkin (n = 40) and FEM (N = 144) frequencies and
    the Richardson extrapolate of FEM N = 72/144 divided by the exact ones.
``mode-shapes``
    Polar plots of Re U and Im U (r = 1 + 0.3 U, dashed: undeformed ring,
    phi = 0 at the top, contact point phi = pi at the bottom, phi clockwise
    towards +X) and V(phi) below (Figs. 5.4-5.13).
``response-psd``
    Response PSDs for several speeds, hybrid model (damped tire, default
    ``tire.eta`` of config/ride.yaml) beside the 2-DOF model (Figs. 6.2-6.12),
    log scales, ``--units rad/s|Hz``.  The hybrid FRF is the full Galerkin
    FRF (:func:`hybrid_frf`), not the time-domain modal model: the latter
    drops the divergent rolling-mode root without a static correction and so
    keeps a spurious constant X_u and T_x response as omega -> 0 (its E(X_u)
    is 12.9x too large at omega_bar = 100, eta = 1.2e-4 s, 40 harmonics).

Other subcommands
-----------------
``tire-ride compare --omega-bar W``: exact, Galerkin (n = 40) and FEM
(N = 144) frequencies of the first 11 modes with relative errors.
``tire-ride shapes --method M --omega-bar W``: mode shapes U, V (complex, as
[re, im]) on a phi grid, Z_u, X_u, Z_s, normalised to max |U| = 1 with U = +1
there (the maximum with phi <= 0 if |U| has two, see :func:`_peak_index`).

Thesis discrepancies seen in these figures
------------------------------------------
* Fig. 5.3 / sec. 5.3 report a "maximum deviation of about 13 %" between
  the methods, at the first frequency, and no FEM values for modes 2-3.  With
  consistent formulations the three methods agree to 4.5e-4 (Galerkin,
  n = 40) and 7e-6 (FEM, N = 144; 2.0e-4 at omega_bar = 100 against the
  exact solution of the printed (5.6), which lacks the momentum flux) over
  the first 11 modes at omega_bar = 0 and 100; the thesis's 13 % is its FE
  model's sqrt(k/m_s) "first mode" (see :mod:`ros2_tire_ride.model.fem`).
* Fig. 6.6 vs 6.7 compares the hybrid Z_u (tire deflection U(pi)) with the
  2-DOF Z_u (absolute hub displacement); use ``--signal hub`` for the
  hybrid's absolute hub height, the like-for-like comparison.
* Fig. 5.9: "the maximum of the imaginary parts reaches 4 % of the maximum
  of the real parts" (mode 1, omega_bar = 100) is the arbitrary phase of the
  thesis's eigenvector (Fig. 5.8: Z_u = -0.9991 - 0.0428i, 2.45 deg); with
  U = +1 at max |U| the rotation-induced Im U is 0.2 %.
* Fig. 5.4: omega_1 = 8.3803 and Z_s/Z_u = 4.552 are consistent with each
  other (k/(k - m_s w^2) = 4.5522 at 8.3803) but one unit of the last digit
  below the exact 8.38039 (4.5526); Figs. 5.5-5.7 round correctly.
* The FEM converges at ~h^3.5 on these meshes (with the consistent T1 of
  :mod:`ros2_tire_ride.model.fem`), so its Richardson extrapolate removes an
  h^4 term, (16 w_144 - w_72)/15: largest error 2.4e-6 against 6.8e-6 for
  N = 144 alone.
"""
from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .model.parameters import HybridParameters, ParameterError, TireParameters

__all__ = ['Line', 'Panel', 'FigureData', 'render', 'FIGURES', 'ring_bifurcation_data',
           'galerkin_convergence_data', 'campbell_data', 'method_comparison_data',
           'mode_shapes_data', 'response_psd_data', 'compare_frequencies', 'mode_shapes',
           'ModeShape', 'natural_frequencies', 'galerkin_mode_shapes', 'register']

METHODS = ('exact', 'galerkin', 'fem')
AXIAL_JUMPS = ('printed', 'consistent')
# a 12-colour palette (matplotlib's tab10 plus two), so lines keep their colour by index
PALETTE = ('#1f77b4', '#ff7f0e', '#2ca02c', '#d62728', '#9467bd', '#8c564b', '#e377c2',
           '#7f7f7f', '#bcbd22', '#17becf', '#000000', '#aa7700')


# ====================================================================== data model

@dataclass
class Line:
    """One drawn line: ``y`` against ``x`` (both 1-D float arrays of equal length)."""

    x: np.ndarray
    y: np.ndarray
    label: str
    style: dict = field(default_factory=dict)     # matplotlib keyword arguments
    legend_text: str | None = None                # legend entry: None -> label, '' -> none

    def to_json(self) -> dict:
        return {'label': self.label, 'x': _jsonable(self.x), 'y': _jsonable(self.y)}


@dataclass
class Panel:
    """One axes.  ``kind='polar'``: x is the angle phi (rad) and the renderer draws
    r = ``radial_offset`` + ``radial_scale`` * y with a dashed circle r = ``radial_offset``."""

    lines: list
    xlabel: str
    ylabel: str
    title: str = ''
    xscale: str = 'linear'
    yscale: str = 'linear'
    kind: str = 'cartesian'
    radial_offset: float = 1.0
    radial_scale: float = 0.3
    ylim: tuple | None = None
    legend: bool = True
    legend_outside: bool = False

    def line(self, label: str) -> Line:
        for ln in self.lines:
            if ln.label == label:
                return ln
        raise KeyError(f'no line {label!r} in panel {self.title!r}; have {[ln.label for ln in self.lines]}')

    def to_json(self) -> dict:
        return {'title': self.title, 'xlabel': self.xlabel, 'ylabel': self.ylabel, 'kind': self.kind,
                'xscale': self.xscale, 'yscale': self.yscale, 'lines': [ln.to_json() for ln in self.lines]}


@dataclass
class FigureData:
    """Everything a figure shows: ``panels`` laid out in ``ncols`` columns."""

    name: str
    title: str
    panels: list
    ncols: int = 1
    notes: list = field(default_factory=list)
    meta: dict = field(default_factory=dict)
    sharey: bool = False

    def panel(self, title_start: str) -> Panel:
        """The panel whose title starts with ``title_start``."""
        for p in self.panels:
            if p.title.startswith(title_start):
                return p
        raise KeyError(f'no panel titled {title_start!r}...; have {[p.title for p in self.panels]}')

    def lines(self):
        return [ln for p in self.panels for ln in p.lines]

    def to_json(self) -> dict:
        return {'name': self.name, 'title': self.title, 'notes': list(self.notes),
                'meta': _jsonable(self.meta), 'panels': [p.to_json() for p in self.panels]}


def _jsonable(o):
    if isinstance(o, dict):
        return {str(k): _jsonable(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_jsonable(v) for v in o]
    if isinstance(o, np.ndarray):
        if np.iscomplexobj(o):
            return [[float(v.real), float(v.imag)] for v in o.ravel()]
        return [None if not np.isfinite(v) else float(v) for v in o.ravel()]
    if isinstance(o, (complex, np.complexfloating)):
        return [float(o.real), float(o.imag)]
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    return o


# ====================================================================== renderer

def render(fig: FigureData, out, dpi: int = 110, size=None) -> Path:
    """Draw ``fig`` into the file ``out`` (format from the suffix: .png, .svg, .pdf)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    out = Path(out)
    n = len(fig.panels)
    ncols = max(1, min(fig.ncols, n))
    nrows = math.ceil(n / ncols)
    size = size or (max(4.8 * ncols, 6.4), 3.9 * nrows + 0.3)
    f = Figure(figsize=size, layout='constrained')
    FigureCanvasAgg(f)
    first = None
    for i, panel in enumerate(fig.panels):
        if panel.kind == 'polar':
            ax = f.add_subplot(nrows, ncols, i + 1, projection='polar')
            ax.set_theta_zero_location('N')
            ax.set_theta_direction(-1)
            ring = np.linspace(0.0, 2 * math.pi, 361)
            ax.plot(ring, np.full_like(ring, panel.radial_offset), '--', color='0.6', lw=0.8)
            rmax = panel.radial_offset
            for ln in panel.lines:
                r = panel.radial_offset + panel.radial_scale * np.asarray(ln.y, float)
                rmax = max(rmax, float(np.nanmax(r)))
                ax.plot(ln.x, r, label=_legend_label(ln), **ln.style)
            ax.set_ylim(0.0, 1.05 * rmax)
            ax.set_yticklabels([])
            ax.set_xticks(np.deg2rad([0, 90, 180, 270]))
            ax.set_xticklabels(['0', 'pi/2', 'pi', '-pi/2'], fontsize=7)
            ax.set_xlabel(panel.xlabel, fontsize=7)
        else:
            share = first if (fig.sharey and first is not None) else None
            ax = f.add_subplot(nrows, ncols, i + 1, sharey=share)
            first = first or ax
            for ln in panel.lines:
                ax.plot(ln.x, ln.y, label=_legend_label(ln), **ln.style)
            ax.set_xscale(panel.xscale)
            ax.set_yscale(panel.yscale)
            ax.set_xlabel(panel.xlabel, fontsize=8)
            ax.set_ylabel(panel.ylabel, fontsize=8)
            ax.tick_params(labelsize=7)
            ax.grid(True, which='major', alpha=0.3)
            if panel.ylim is not None:
                ax.set_ylim(*panel.ylim)
        ax.set_title(panel.title, fontsize=8)
        n_entries = sum(1 for ln in panel.lines if _legend_label(ln) != '_nolegend_')
        if panel.legend and n_entries:
            ncol = 2 if n_entries > 12 else 1
            if panel.legend_outside:
                ax.legend(fontsize=6, ncol=ncol, loc='center left', bbox_to_anchor=(1.01, 0.5))
            else:
                ax.legend(fontsize=6, ncol=ncol, loc='best', framealpha=0.8)
    import textwrap
    f.suptitle(textwrap.fill(fig.title, width=int(14 * size[0])), fontsize=10)
    out.parent.mkdir(parents=True, exist_ok=True)
    f.savefig(out, dpi=dpi)
    return out


def _legend_label(ln: Line) -> str:
    if ln.legend_text is None:
        return ln.label
    return ln.legend_text or '_nolegend_'


# ====================================================================== helpers

def undamped(p: HybridParameters) -> HybridParameters:
    """The same tire, vehicle and speed without suspension and tire damping (ch. 4-5)."""
    return dataclasses.replace(p, vehicle=dataclasses.replace(p.vehicle, c=0.0),
                               tire=dataclasses.replace(p.tire, eta=0.0))


def _is_thesis(p: HybridParameters) -> bool:
    """True for the tire and vehicle of Table 5.1 (damping aside)."""
    t = dataclasses.replace(p.tire, eta=0.0)
    v = p.vehicle
    return t == TireParameters() and (v.m_s, v.m_w, v.k) == (200.0, 30.0, 18000.0)


def natural_frequencies(p: HybridParameters, method: str, n_modes: int = 11, harmonics: int = 40,
                        elements: int = 144, axial_jump: str = 'printed') -> np.ndarray:
    """First ``n_modes`` undamped natural frequencies (rad/s) of the hybrid model by ``method``."""
    pu = undamped(p)
    if method == 'exact':
        from .model import exact
        w = exact.natural_frequencies(pu, n_modes=n_modes, axial_jump=axial_jump)
    elif method == 'galerkin':
        from .model import galerkin
        w = galerkin.natural_frequencies(pu, harmonics)
    elif method == 'fem':
        from .model import fem
        w = fem.natural_frequencies(pu, n_elements=elements, n_modes=n_modes)
    else:
        raise ParameterError('--method', f'{method!r} is not allowed; allowed: {", ".join(METHODS)}')
    w = np.asarray(w, float)[:n_modes]
    if w.size < n_modes:
        what = {'galerkin': f'{harmonics} harmonics', 'fem': f'{elements} elements'}.get(method, 'the scan')
        raise ParameterError('--modes', f'{method} with {what} has only {w.size} modes; '
                             f'ask for at most {w.size}')
    return w


def _omega_bar_ok(p: HybridParameters, ob: float, name: str) -> float:
    ob = float(ob)
    crit = p.tire.critical_omega_bar
    if not math.isfinite(ob) or ob < 0 or ob >= crit:
        raise ParameterError(name, f'{ob!r} rad/s is outside the allowed range [0, {crit:.6g}) rad/s '
                             '(ring critical speed sqrt(E/rho)/a, eq. 2.2)')
    return ob


# ====================================================================== ring (ch. 2)

def ring_bifurcation_data(tire: TireParameters, omega_bars=None, harmonics=range(11),
                          split_rad_s: float = 2000.0) -> FigureData:
    """Figs. 2.2-2.5: ring natural frequencies vs omega_bar, rotating and non-rotating frame.

    For each harmonic n >= 1 and each frame there are four lines: the lower
    (radial-dominant) and upper (tangential-dominant) branch, each as a
    positive-going and a negative-going wave (sec. 2.2, 2.3: magnitudes of
    the signed roots, direction from the sign rule of
    :mod:`~ros2_tire_ride.model.ring`); n = 0 (breathing) has one line.  A
    line goes to the "below" panel if its value at the first omega_bar is
    <= ``split_rad_s``.
    """
    from .model.ring import ring_frequencies
    ob = np.linspace(0.0, 120.0, 61) if omega_bars is None else np.asarray(omega_bars, float)
    panels = []
    figs = {('rotating', 0): '2.2', ('rotating', 1): '2.3', ('non-rotating', 0): '2.4',
            ('non-rotating', 1): '2.5'}
    for frame in ('rotating', 'non-rotating'):
        low = Panel([], 'omega_bar, ring angular velocity (rad/s)', 'natural frequency omega (rad/s)',
                    f'{frame} frame, below {split_rad_s:g} rad/s (Fig. {figs[frame, 0]})')
        high = Panel([], low.xlabel, low.ylabel,
                     f'{frame} frame, above {split_rad_s:g} rad/s (Fig. {figs[frame, 1]})')
        for n in harmonics:
            color = PALETTE[int(n) % len(PALETTE)]
            modes = [ring_frequencies(tire, w, int(n), frame=frame) for w in ob]
            if n == 0:
                y = np.array([m.frequencies_rad_s.max() for m in modes])
                lines = [Line(ob, y, 'n=0 breathing', {'color': color})]
            else:
                lines = []
                for sign, word, ls in ((+1, 'positive-going', '-'), (-1, 'negative-going', '--')):
                    Y = np.full((ob.size, 2), np.nan)
                    for i, m in enumerate(modes):
                        v = m.positive_going_rad_s if sign > 0 else m.negative_going_rad_s
                        Y[i, :min(2, v.size)] = v[:2]
                    for b, branch in enumerate(('lower', 'upper')):
                        lines.append(Line(ob, Y[:, b], f'n={n} {branch} {word}',
                                          {'color': color, 'linestyle': ls}))
            for ln in lines:
                panel = low if ln.y[0] <= split_rad_s else high
                # one legend entry per n and panel (colour = n; line style = direction)
                ln.legend_text = '' if any(o.style['color'] == color for o in panel.lines) else f'n={n}'
                panel.lines.append(ln)
        panels += [low, high]
    for p in panels:
        p.legend_outside = True
    return FigureData('ring-bifurcation', 'Center-fixed rotating ring: natural frequencies vs omega_bar '
                      '(solid: positive-going, dashed: negative-going)', panels, ncols=2,
                      meta={'harmonics': [int(n) for n in harmonics]})


# ====================================================================== Galerkin convergence (sec. 4.2)

def galerkin_convergence_data(p: HybridParameters, harmonics=range(1, 21), n_modes: int = 11,
                              reference: str = 'exact', axial_jump: str = 'consistent',
                              split_rad_s: float = 1000.0, unresolved_ratio: float = 1.5) -> FigureData:
    """Figs. 4.2-4.5: Galerkin frequencies w_i(n) / w_ref_i vs N_hat = 2n + 1.

    ``reference='exact'``: the exact solution (ch. 5) with ``axial_jump``
    (at omega_bar = 0 both forms coincide); ``'last'``: the Galerkin model
    with the largest n (the thesis normalises by n = 5).  Mode i's line starts
    at the first n whose model has at least i modes (index matching, as in
    the thesis) and whose i-th frequency is below ``unresolved_ratio`` times
    the reference: with few harmonics the i-th frequency of the model can
    belong to a higher ring harmonic (4.6 w_4 for mode 4 with n = 1), which
    is not a poor approximation of mode i but a different mode.  Panels:
    modes with w_ref below / above ``split_rad_s``.
    """
    from .model import galerkin
    pu = undamped(p)
    ns = sorted(int(n) for n in harmonics)
    W = {n: galerkin.natural_frequencies(pu, n) for n in ns}
    if reference == 'exact':
        wref = natural_frequencies(pu, 'exact', n_modes, axial_jump=axial_jump)
        ref_text = f'exact solution ({axial_jump} axial jump)' if pu.omega_bar > 0 else 'exact solution'
    elif reference == 'last':
        wref = W[ns[-1]][:n_modes]
        ref_text = f'Galerkin n = {ns[-1]}'
    else:
        raise ParameterError('--reference', f'{reference!r} is not allowed; allowed: exact, last')
    xl = 'number of admissible functions N_hat = 2n + 1 (-)'
    yl = 'omega_i(n) / omega_i,ref (-)'
    low = Panel([], xl, yl, f'frequencies below {split_rad_s:g} rad/s')
    high = Panel([], xl, yl, f'frequencies above {split_rad_s:g} rad/s')
    for i in range(min(n_modes, wref.size)):
        nn = [n for n in ns if W[n].size > i and W[n][i] < unresolved_ratio * wref[i]]
        if not nn:
            continue
        y = np.array([W[n][i] / wref[i] for n in nn])
        ln = Line(np.array([2 * n + 1 for n in nn], float), y, f'mode {i + 1} ({wref[i]:.1f} rad/s)',
                  {'color': PALETTE[i % len(PALETTE)], 'marker': '.', 'markersize': 3})
        (low if wref[i] < split_rad_s else high).lines.append(ln)
    panels = [pn for pn in (low, high) if pn.lines]
    for pn in panels:
        top = max(float(np.max(ln.y)) for ln in pn.lines)
        pn.ylim = (min(0.995, min(float(np.min(ln.y)) for ln in pn.lines) - 0.005),
                   min(unresolved_ratio, max(1.02, top + 0.01)))
    return FigureData('galerkin-convergence', f'Galerkin convergence, omega_bar = {pu.omega_bar:g} rad/s '
                      f'(reference: {ref_text}; Figs. 4.2-4.5)', panels, ncols=2,
                      notes=[f'points with omega_i(n) >= {unresolved_ratio:g} omega_i,ref (mode not yet '
                             'resolved by n harmonics) are left out'],
                      meta={'omega_bar': pu.omega_bar, 'reference': ref_text, 'reference_rad_s': wref,
                            'harmonics': ns})


# ====================================================================== Campbell diagram (Fig. 5.2)

def campbell_data(p: HybridParameters, method: str = 'galerkin', omega_bars=None, n_modes: int = 11,
                  harmonics: int = 40, elements: int = 144, axial_jump: str = 'printed') -> FigureData:
    """Fig. 5.2: the first ``n_modes`` natural frequencies vs omega_bar (lines by rank)."""
    from . import thesis_data
    ob = np.arange(0.0, 121.0, 10.0) if omega_bars is None else np.asarray(omega_bars, float)
    W = np.array([natural_frequencies(p.with_omega_bar(float(w)), method, n_modes, harmonics, elements,
                                      axial_jump) for w in ob])
    what = {'galerkin': f'Galerkin n = {harmonics}', 'fem': f'FEM N = {elements}',
            'exact': f'exact ({axial_jump} axial jump)'}[method]
    panel = Panel([], 'omega_bar, tire angular velocity (rad/s)  [v = omega_bar a]',
                  'natural frequency omega (rad/s)', what, legend_outside=True)
    for i in range(n_modes):
        panel.lines.append(Line(ob, W[:, i], f'mode {i + 1}', {'color': PALETTE[i % len(PALETTE)]}))
    notes = []
    if _is_thesis(p) and n_modes <= 11:
        tx = np.array([w for w in thesis_data.TABLE_5_1 for _ in range(n_modes)], float)
        ty = np.array([v for w in thesis_data.TABLE_5_1 for v in thesis_data.TABLE_5_1[w][:n_modes]])
        panel.lines.append(Line(tx, ty, 'Table 5.1 (thesis)', {'linestyle': 'none', 'marker': 'o',
                                                              'markerfacecolor': 'none', 'color': 'k'}))
        notes.append('Table 5.1 prints only omega_bar = 0 and 100 (the other columns are withheld)')
    return FigureData('campbell', 'Hybrid quarter car: natural frequencies vs tire speed (Fig. 5.2)',
                      [panel], notes=notes, meta={'method': method, 'omega_bar': ob, 'frequencies_rad_s': W})


# ====================================================================== three methods (Fig. 5.3)

def compare_frequencies(p: HybridParameters, n_modes: int = 11, harmonics: int = 40, elements: int = 144,
                        axial_jump: str = 'printed') -> dict:
    """Exact, Galerkin (``harmonics``) and FEM (``elements``) frequencies with relative errors."""
    we = natural_frequencies(p, 'exact', n_modes, axial_jump=axial_jump)
    wg = natural_frequencies(p, 'galerkin', n_modes, harmonics=harmonics)
    wf = natural_frequencies(p, 'fem', n_modes, elements=elements)
    modes = [{'mode': i + 1, 'exact': float(e), 'galerkin': float(g), 'fem': float(f),
              'rel_error_galerkin': float((g - e) / e), 'rel_error_fem': float((f - e) / e)}
             for i, (e, g, f) in enumerate(zip(we, wg, wf))]
    return {'omega_bar': float(p.omega_bar), 'harmonics': int(harmonics), 'elements': int(elements),
            'axial_jump': axial_jump, 'modes': modes}


def method_comparison_data(p: HybridParameters, omega_bars=(0.0, 100.0), n_modes: int = 11,
                           harmonics: int = 40, elements: int = 144,
                           axial_jump: str = 'printed') -> FigureData:
    """Fig. 5.3: omega_method / omega_exact vs mode number, one panel per omega_bar.

    Lines: Galerkin (``harmonics``), FEM (``elements``) and the Richardson
    extrapolate (16 w_N - w_{N/2}) / 15 of FEM (its leading h^4 term, see the
    module docstring).
    """
    from .model import fem
    panels = []
    for ob in omega_bars:
        q = p.with_omega_bar(float(ob))
        c = compare_frequencies(q, n_modes, harmonics, elements, axial_jump)
        we = np.array([m['exact'] for m in c['modes']])
        k = np.arange(1, n_modes + 1, dtype=float)
        lines = [Line(k, np.array([m['galerkin'] for m in c['modes']]) / we, f'Galerkin n = {harmonics}',
                      {'marker': 'o', 'color': PALETTE[0]}),
                 Line(k, np.array([m['fem'] for m in c['modes']]) / we, f'FEM N = {elements}',
                      {'marker': 's', 'color': PALETTE[1]})]
        if elements % 2 == 0:
            wh = fem.natural_frequencies(undamped(q), n_elements=elements // 2, n_modes=n_modes)[:n_modes]
            wr = (16 * np.array([m['fem'] for m in c['modes']]) - wh) / 15
            lines.append(Line(k, wr / we, f'FEM Richardson {elements // 2}/{elements} (h^4)',
                              {'marker': 'x', 'color': PALETTE[2], 'linestyle': ':'}))
        panels.append(Panel(lines, 'mode number (-)', 'omega / omega_exact (-)',
                            f'omega_bar = {float(ob):g} rad/s'))
    return FigureData('method-comparison', 'Natural frequencies by three methods, normalised by the exact '
                      'solution (Fig. 5.3)', panels, ncols=len(panels))


# ====================================================================== mode shapes (Figs. 5.4-5.13)

@dataclass
class ModeShape:
    """One mode, time dependence e^{j omega t}, normalised so that max |U| = 1 with U = +1 there
    (at the maximum with phi <= 0 if there are two, see :func:`_peak_index`)."""

    omega: float
    phi: np.ndarray
    U: np.ndarray
    V: np.ndarray
    Z_u: complex
    X_u: complex
    Z_s: complex

    def to_json(self, index: int) -> dict:
        return {'mode': index, 'omega_rad_s': self.omega, 'U': _jsonable(np.asarray(self.U, complex)),
                'V': _jsonable(np.asarray(self.V, complex)), 'Z_u': _jsonable(complex(self.Z_u)),
                'X_u': _jsonable(complex(self.X_u)), 'Z_s': _jsonable(complex(self.Z_s))}


def _normalise(shape: ModeShape, scale: complex) -> ModeShape:
    return ModeShape(shape.omega, shape.phi, shape.U / scale, shape.V / scale, shape.Z_u / scale,
                     shape.X_u / scale, shape.Z_s / scale)


_FINE = np.linspace(-math.pi, math.pi, 2049)    # symmetric about phi = 0


def _peak_index(absU: np.ndarray, tie: float = 1e-7) -> int:
    """Index of max |U| on a grid; among (near-)equal local maxima the one with the smallest phi.

    Every mode has |U(phi)| = |U(-phi)| (mirror + time reversal maps a mode of
    the rotating tire onto itself, and the FE mesh is symmetric too), so the
    maximum is at 0, pi, or a pair +-phi*; taking phi* <= 0 makes the sign and
    phase of the three methods' shapes agree.
    """
    a = np.asarray(absU, float)
    left = np.concatenate([[-np.inf], a[:-1]])
    right = np.concatenate([a[1:], [-np.inf]])
    peaks = np.nonzero((a >= left) & (a >= right))[0]
    top = a[peaks].max()
    return int(peaks[a[peaks] >= top * (1 - tie)][0])


def _peak_scale(U_at) -> complex:
    """U(phi*) at the maximum of |U| (grid :data:`_FINE`, :func:`_peak_index`, Brent refinement)."""
    from scipy import optimize
    Uf = np.abs(U_at(_FINE))
    j = _peak_index(Uf)
    lo, hi = _FINE[max(j - 1, 0)], _FINE[min(j + 1, _FINE.size - 1)]
    r = optimize.minimize_scalar(lambda x: -abs(U_at(np.array([x]))[0]), bounds=(lo, hi), method='bounded',
                                 options={'xatol': 1e-12})
    pm = float(r.x) if -r.fun >= Uf[j] else float(_FINE[j])
    return complex(U_at(np.array([pm]))[0])


def galerkin_mode_shapes(p: HybridParameters, harmonics: int = 40, n_modes: int = 4, phi=None):
    """Mode shapes of the undamped Galerkin model (sec. 4.2) on ``phi``.

    Eigenvectors of the first-order form of M q'' + G q' + K q = 0 (G the
    gyroscopic matrix) of :func:`ros2_tire_ride.model.galerkin.build`; the
    eigenvalue lambda = +j omega gives the e^{j omega t} mode.  q = [U cos/sin
    coefficients, V coefficients, Z_s]; U(phi) = B(phi) q_U, Z_u = U(pi),
    X_u = V(pi).  Normalised so that max |U| = 1 (maximum located by a fine
    grid and Brent refinement) with U = +1 there.
    """
    import scipy.linalg

    from .model import galerkin
    g = galerkin.build(undamped(p), int(harmonics))
    s = g.system
    nd = s.M.shape[0]
    Minv = np.linalg.inv(s.M)
    A = np.block([[np.zeros((nd, nd)), np.eye(nd)], [-Minv @ s.K, -Minv @ s.C]])
    lam, X = scipy.linalg.eig(A)
    scale = np.abs(lam).max()
    keep = np.nonzero((lam.imag > 1e-6 * scale) & (np.abs(lam.real) <= 1e-6 * np.abs(lam)))[0]
    keep = keep[np.argsort(lam.imag[keep])][:n_modes]
    phi = np.linspace(-math.pi, math.pi, 361) if phi is None else np.asarray(phi, float)
    Bp, Bpi = g.ring_basis(phi), g.ring_basis(np.array([math.pi]))
    out = []
    for i in keep:
        qU, qV, zs = g.split(X[:nd, i])
        shape = ModeShape(float(lam[i].imag), phi, Bp @ qU, Bp @ qV, complex((Bpi @ qU)[0]),
                          complex((Bpi @ qV)[0]), complex(zs))
        out.append(_normalise(shape, _peak_scale(lambda x, qU=qU: g.ring_basis(x) @ qU)))
    return out


def mode_shapes(p: HybridParameters, method: str = 'exact', n_modes: int = 4, harmonics: int = 40,
                elements: int = 144, points: int = 361, axial_jump: str = 'printed',
                static_relation: str = 'consistent') -> list[ModeShape]:
    """First ``n_modes`` undamped mode shapes by ``method``, max |U| = 1 with U = +1 there.

    exact and galerkin: on ``points`` equally spaced phi in [-pi, pi]; fem:
    on its nodes and equally spaced points inside the elements (at least
    ``points`` in all, plus phi = pi = the contact node again), maximum over
    that grid.  ``axial_jump``: exact solution only; ``static_relation``: FEM
    only (``fem.STATIC_RELATIONS``).
    """
    pu = undamped(p)
    if method == 'exact':
        from .model import exact
        phi = np.linspace(-math.pi, math.pi, points)
        w = natural_frequencies(pu, 'exact', n_modes, axial_jump=axial_jump)
        out = []
        for wi in w:
            s = exact.mode_shape(pu, float(wi), phi, axial_jump=axial_jump, normalize=None)
            shape = ModeShape(s.omega, s.phi, s.U, s.V, s.Z_u, s.X_u, s.Z_s)
            out.append(_normalise(shape, _peak_scale(lambda x, s=s: s.evaluate(x)[0])))
        return out
    if method == 'galerkin':
        out = galerkin_mode_shapes(pu, harmonics, n_modes, np.linspace(-math.pi, math.pi, points))
        if len(out) < n_modes:
            raise ParameterError('--modes', f'galerkin with {harmonics} harmonics has only {len(out)} modes')
        return out
    if method == 'fem':
        from .model import fem
        ppe = max(1, math.ceil((points - 1) / elements))
        ms = fem.mode_shapes(pu, n_elements=elements, n_modes=n_modes, points_per_element=ppe,
                             static_relation=static_relation)
        if ms.omega.size < n_modes:
            raise ParameterError('--modes', f'fem with {elements} elements has only {ms.omega.size} modes')
        phi = np.append(ms.phi, math.pi)
        out = []
        for i in range(n_modes):
            U = np.append(ms.U[i], ms.U[i][0])
            V = np.append(ms.V[i], ms.V[i][0])
            shape = ModeShape(float(ms.omega[i]), phi, U, V, complex(ms.Z_u[i]), complex(ms.X_u[i]),
                              complex(ms.Z_s[i]))
            out.append(_normalise(shape, U[_peak_index(np.abs(U))]))
        return out
    raise ParameterError('--method', f'{method!r} is not allowed; allowed: {", ".join(METHODS)}')


def _c(z: complex) -> str:
    """Short text of a complex amplitude; parts below 1e-6 |z| (round-off) are dropped."""
    z = complex(z)
    if abs(z) < 1e-12:
        return '0'
    re = z.real if abs(z.real) >= 1e-6 * abs(z) else 0.0
    im = z.imag if abs(z.imag) >= 1e-6 * abs(z) else 0.0
    if im == 0.0:
        return f'{re:.4g}'
    if re == 0.0:
        return f'{im:.4g}j'
    return f'{re:.4g}{im:+.4g}j'


def mode_shapes_data(p: HybridParameters, method: str = 'exact', n_modes: int = 4, harmonics: int = 40,
                     elements: int = 144, axial_jump: str = 'printed', points: int = 361) -> FigureData:
    """Figs. 5.4-5.13: per mode a polar plot of Re U, Im U and a plot of Re V, Im V vs phi."""
    shapes = mode_shapes(p, method, n_modes, harmonics, elements, points, axial_jump)
    top, bottom = [], []
    for i, s in enumerate(shapes):
        cap = (f'mode {i + 1}: omega = {s.omega:.4f} rad/s\nZ_s = {_c(s.Z_s)}, Z_u = {_c(s.Z_u)}\n'
               f'X_u = {_c(s.X_u)}')
        top.append(Panel([Line(s.phi, s.U.real, 'Re U', {'color': PALETTE[0]}),
                          Line(s.phi, s.U.imag, 'Im U', {'color': PALETTE[3], 'linestyle': '-.'})],
                         'U: r = 1 + 0.3 U (-), phi = pi at the road', 'U / max|U| (-)', cap,
                         kind='polar', radial_offset=1.0, radial_scale=0.3, legend=(i == 0)))
        bottom.append(Panel([Line(s.phi, s.V.real, 'Re V', {'color': PALETTE[0]}),
                             Line(s.phi, s.V.imag, 'Im V', {'color': PALETTE[3], 'linestyle': '-.'})],
                            'phi (rad)', 'V / max|U| (-)', f'mode {i + 1}: tangential displacement V',
                            legend=(i == 0)))
    what = {'galerkin': f'Galerkin n = {harmonics}', 'fem': f'FEM N = {elements}',
            'exact': 'exact solution'}[method]
    return FigureData('mode-shapes', f'Mode shapes, omega_bar = {p.omega_bar:g} rad/s, {what} '
                      '(max |U| = 1; Figs. 5.4-5.13)', top + bottom, ncols=len(shapes),
                      meta={'method': method, 'omega_bar': p.omega_bar,
                            'omega_rad_s': np.array([s.omega for s in shapes])})


# ====================================================================== response PSDs (Figs. 6.2-6.12)

PSD_SIGNALS = ('T_z', 'T_x', 'Z_u', 'X_u', 'Z_s', 'a_s', 'hub', 'Z_r')
_UNIT = {'T_z': 'N', 'T_x': 'N', 'Z_u': 'm', 'X_u': 'm', 'Z_s': 'm', 'a_s': 'm/s^2', 'hub': 'm', 'Z_r': 'm'}
_DESCRIPTION = {'T_z': 'vertical contact force', 'T_x': 'horizontal contact force',
                'Z_u': 'hub vertical displacement', 'X_u': 'hub horizontal displacement',
                'Z_s': 'body (sprung mass) displacement', 'a_s': 'body acceleration',
                'hub': 'absolute hub height', 'Z_r': 'road elevation'}
_FIG = {'T_z': ('6.3', '6.4'), 'T_x': ('6.5', None), 'Z_u': ('6.6', '6.7'), 'X_u': ('6.8', None),
        'Z_s': ('6.9', '6.10'), 'a_s': ('6.11', '6.12'), 'hub': (None, '6.7'), 'Z_r': ('6.2', '6.2')}
# 2-DOF key of each signal (quarter_car.frf); None: the 2-DOF model has no such output
_QC_KEY = {'T_z': 'T_z', 'T_x': None, 'Z_u': 'Z_u', 'X_u': None, 'Z_s': 'Z_s', 'a_s': 'a_s', 'hub': 'Z_u',
           'Z_r': 'Z_r'}


def psd_unit(signal: str, units: str) -> str:
    u = _UNIT[signal]
    base = f'({u})^2' if '/' in u else f'{u}^2'
    return f'{base}/Hz' if units == 'Hz' else f'{base}/(rad/s)'


def psd_grid(omega_min: float, omega_max: float, n_points: int, poles=()) -> np.ndarray:
    """Log-spaced omega grid on [omega_min, omega_max] refined around lightly damped poles.

    For every pole -sigma + j omega_d in the band with sigma < omega_d / 2,
    points omega_d + sigma t are added: uniformly spaced t = -8, -7.75, ..., 8
    (the trapezoidal rule is then spectrally accurate on the Lorentzian core
    of the peak) and geometrically spaced |t| = 8 * 2^(k/4) up to 64 on the
    flanks.  The trapezoidal integral of the plotted PSD is then the mean
    square to ~1e-4 (see test_plots.py).
    """
    w = np.geomspace(omega_min, omega_max, int(n_points))
    core = np.arange(-32, 33) / 4.0
    flank = 8.0 * 2.0 ** (np.arange(1, 13) / 4.0)
    t = np.concatenate([-flank[::-1], core, flank])
    extra = []
    for lam in np.asarray(poles, complex).ravel():
        wd, sg = abs(lam.imag), abs(lam.real)
        if omega_min < wd < omega_max and sg < 0.5 * wd:
            extra.append(wd + sg * t)
    if extra:
        w = np.concatenate([w] + extra)
    w = np.unique(np.concatenate([w[(w > omega_min) & (w < omega_max)], [omega_min, omega_max]]))
    return w


def default_eta() -> float:
    """``tire.eta`` of config/ride.yaml (the damped tire of the node suite)."""
    from .cli import config_dir
    from .model.parameters import load_parameter_file
    return float(load_parameter_file(config_dir() / 'ride.yaml')['tire.eta'])


def hybrid_frf(q: HybridParameters, harmonics: int = 20, batch: int = 8):
    """Full FRF Z_r -> outputs of the Galerkin hybrid model (sec. 6.3) and its poles.

    The harmonic-excitation FRF of (6.13) that the thesis uses: the direct
    solve of :meth:`SecondOrderSystem.frf <ros2_tire_ride.model.system.SecondOrderSystem.frf>`
    (= ``HybridModel.frf``), in batches of ``batch`` frequencies.  Every mode
    takes part, including the real divergent root of the rolling mode at
    omega_bar > 0 that the time-domain modal model drops (see
    :mod:`ros2_tire_ride.model.modal`); a static road lift then gives no
    horizontal hub motion (X_u, T_x -> 0 as omega -> 0).  An eigen-expansion
    would be faster but loses T_x and X_u below ~1 rad/s to cancellation
    (eigenvector condition ~1e6).  Returns (frf(omega) -> dict of complex
    arrays, poles with Im > 0).
    """
    from .model import galerkin
    g = galerkin.build(q, int(harmonics))
    system = g.system

    def frf(omega):
        w = np.atleast_1d(np.asarray(omega, float))
        parts = [system.frf(w[i:i + batch]) for i in range(0, w.size, batch)]
        return {k: np.concatenate([p_[k] for p_ in parts]) for k in parts[0]}

    lam = galerkin.damped_eigenvalues(q, int(harmonics), model=g)
    return frf, lam[lam.imag > 0]


def response_psd_data(p: HybridParameters, signal: str = 'T_z', omega_bars=(20.0, 40.0, 60.0, 80.0, 100.0),
                      units: str = 'rad/s', convention: str = 'physical', harmonics: int = 20,
                      eta: float | None = None, road: str = 'thesis', n_points: int = 1500,
                      band_rad_s=(0.1, 1000.0)) -> FigureData:
    """Figs. 6.2-6.12: PSD of ``signal`` vs frequency for several speeds, hybrid beside 2-DOF.

    Hybrid: ``p`` with tire damping ``eta`` (default :func:`default_eta`),
    the full FRF of the Galerkin model with ``harmonics`` (:func:`hybrid_frf`;
    20 harmonics put the modes below 1000 rad/s within 0.3 %; ``tire-ride
    response`` integrates the modal model of 40 harmonics instead, which
    agrees for T_z, Z_u, Z_s, a_s but not at low frequency for T_x, X_u, see
    test_plots.py).
    2-DOF: :class:`~ros2_tire_ride.model.quarter_car.QuarterCarParameters`
    with m_s, k, c of ``p`` (m_u = 42 kg, k_t = 180 kN/m: Table 6.2).  PSD of
    :func:`ros2_tire_ride.model.response.response_psd`: ``'physical'``
    one-sided, ``'thesis'`` two-sided (eq. 6.15, 6.16); ``units='Hz'`` plots
    f = omega / 2 pi and 2 pi S(omega), so each line integrates to the same
    value in either unit: the mean square (``meta['mean_square_factor']`` =
    1, or 2 for the two-sided thesis convention) over ``band_rad_s``.
    """
    from .model import quarter_car, response
    if signal not in PSD_SIGNALS:
        raise ParameterError('--signal', f'{signal!r} is not allowed; allowed: {", ".join(PSD_SIGNALS)}')
    if units not in ('rad/s', 'Hz'):
        raise ParameterError('--units', f'{units!r} is not allowed; allowed: rad/s, Hz')
    if convention not in ('physical', 'thesis'):
        raise ParameterError('--convention', f'{convention!r} is not allowed; allowed: physical, thesis')
    eta = default_eta() if eta is None else float(eta)
    try:
        tire = dataclasses.replace(p.tire, eta=eta)
    except ParameterError as exc:
        raise ParameterError('--eta', str(exc)) from None
    from .cli import road_psd_option
    psd_road = road_psd_option(road)
    lo, hi = (float(b) for b in band_rad_s)
    hz = units == 'Hz'
    xl = 'frequency f (Hz)' if hz else 'frequency omega (rad/s)'
    yl = f'{signal} PSD ({psd_unit(signal, units)})'
    fig_h, fig_q = _FIG[signal]
    ph = Panel([], xl, yl, f'hybrid model (eta = {eta:g} s, n = {harmonics})'
               + (f', Fig. {fig_h}' if fig_h else ''), xscale='log', yscale='log')
    qk = _QC_KEY[signal]
    pq = Panel([], xl, yl, '2-DOF quarter car' + (f', Fig. {fig_q}' if fig_q else ''),
               xscale='log', yscale='log')
    qc = quarter_car.QuarterCarParameters(m_s=p.vehicle.m_s, k=p.vehicle.k, c=p.vehicle.c)
    key = 'hub' if signal == 'hub' else signal
    for i, ob in enumerate(omega_bars):
        ob = _omega_bar_ok(p, ob, '--omega-bars')
        if ob <= 0:
            raise ParameterError('--omega-bars', 'the road excitation needs omega_bar > 0 (speed v = omega_bar a)')
        q = dataclasses.replace(p, tire=tire, omega_bar=ob)
        v = q.speed
        label = f'omega_bar = {ob:g} rad/s (v = {v:.3g} m/s)'
        style = {'color': PALETTE[i % len(PALETTE)], 'lw': 0.9}
        frf, poles = hybrid_frf(q, harmonics)
        w = psd_grid(lo, hi, n_points, poles)
        S = response.response_psd(frf, w, v, road=psd_road, convention=convention)[key]
        ph.lines.append(Line(w / (2 * math.pi) if hz else w, S * (2 * math.pi) if hz else S, label, style))
        if qk is not None:
            w2 = psd_grid(lo, hi, n_points, quarter_car.damped_poles(qc))
            S2 = response.response_psd(lambda x: quarter_car.frf(qc, x), w2, v, road=psd_road,
                                       convention=convention)[qk]
            pq.lines.append(Line(w2 / (2 * math.pi) if hz else w2, S2 * (2 * math.pi) if hz else S2,
                                 label, style))
    notes = []
    if signal == 'Z_u':
        notes.append('hybrid Z_u is the tire deflection U(pi); 2-DOF Z_u is the absolute hub displacement '
                     '(as in Figs. 6.6/6.7); --signal hub compares absolute hub heights')
    if signal == 'T_z':
        notes.append("2-DOF T_z is the thesis's k_t Z_u (Z_u absolute), not the tire force k_t (Z_u - Z_r)")
    if signal == 'hub':
        notes.append('hybrid: absolute hub height Z_u + Z_r; 2-DOF: Z_u (absolute)')
    if qk is None:
        notes.append(f'the 2-DOF model has no {signal} (no horizontal degree of freedom)')
    if eta == 0 and signal not in ('Z_r',):
        notes.append('tire.eta = 0: the ring modes are undamped, their PSD peaks are unbounded and not '
                     'resolved by any grid (give --eta > 0)')
    panels = [ph] + ([pq] if pq.lines else [])
    title = f'{_DESCRIPTION[signal]} {signal}: response PSD ({convention} convention, road: {road})'
    return FigureData('response-psd', title, panels, ncols=len(panels), notes=notes, sharey=True,
                      meta={'signal': signal, 'units': units, 'convention': convention, 'eta': eta,
                            'harmonics': harmonics, 'omega_bars': [float(o) for o in omega_bars],
                            'band_rad_s': [lo, hi],
                            'mean_square_factor': 2.0 if convention == 'thesis' else 1.0})


def comfort_spectra_data(p: HybridParameters, speeds=(12.8, 19.2, 32.0), eta: float | None = None,
                         road: str = 'thesis', harmonics: int = 10, n_points: int = 1500,
                         band_hz=(0.1, 100.0)) -> FigureData:
    """Body acceleration PSD, unweighted beside ISO 2631-1 Wk-weighted (one-sided, Hz).

    Hybrid model (the modal model the nodes integrate, ``harmonics``, tire
    damping ``eta``) on ``road``; weighted = |Wk(f)|^2 times unweighted
    (:func:`ros2_tire_ride.model.comfort.weighting_magnitude`), so the area
    under a weighted line is a_w^2 over ``band_hz`` (``meta['a_w']``).
    """
    from .model import comfort, response
    from .model.hybrid import HybridModel
    eta = default_eta() if eta is None else float(eta)
    from .cli import road_psd_option
    psd_road = road_psd_option(road)
    xl, yl = 'frequency f (Hz)', 'a_s PSD ((m/s^2)^2/Hz)'
    pu = Panel([], xl, yl, 'unweighted a_s', xscale='log', yscale='log')
    pw = Panel([], xl, yl, 'ISO 2631-1 Wk-weighted a_s', xscale='log', yscale='log')
    a_w = {}
    for i, v in enumerate(speeds):
        q = dataclasses.replace(p, tire=dataclasses.replace(p.tire, eta=eta)).with_speed(float(v))
        m = HybridModel(q, harmonics).modal
        w = psd_grid(2 * math.pi * band_hz[0], 2 * math.pi * band_hz[1], n_points, m.lam)
        f = w / (2 * math.pi)
        S = response.response_psd(m.frf, w, q.speed, road=psd_road)['a_s'] * 2 * math.pi   # per Hz
        W2 = comfort.weighting_magnitude('Wk', f) ** 2
        label = f'v = {q.speed:.3g} m/s'
        style = {'color': PALETTE[i % len(PALETTE)], 'lw': 0.9}
        pu.lines.append(Line(f, S, label, style))
        pw.lines.append(Line(f, W2 * S, label, style))
        a_w[label] = float(np.sqrt(np.trapezoid(W2 * S, f)))
    return FigureData('comfort-spectra', f'Body acceleration, unweighted and Wk-weighted (road: {road}, '
                      f'eta = {eta:g} s)', [pu, pw], ncols=2, sharey=True,
                      notes=[f'a_w ({k}) = {x:.3g} m/s^2' for k, x in a_w.items()],
                      meta={'a_w': a_w, 'band_hz': list(band_hz), 'eta': eta, 'harmonics': harmonics})


# ====================================================================== CLI

FIGURES = ('ring-bifurcation', 'galerkin-convergence', 'campbell', 'method-comparison', 'mode-shapes',
           'response-psd', 'comfort-spectra')


def _params(args) -> HybridParameters:
    """Parameters of ``--params`` (default config/thesis.yaml), as ``tire-ride modes`` reads them."""
    from .cli import config_dir
    from .model.parameters import hybrid_from_flat, load_parameter_file
    return hybrid_from_flat(load_parameter_file(args.params or config_dir() / 'thesis.yaml'))


def _float_list(text: str, name: str) -> list[float]:
    try:
        vals = [float(x) for x in str(text).split(',') if x.strip()]
    except ValueError:
        raise ParameterError(name, f'{text!r} is not a comma-separated list of numbers') from None
    if not vals:
        raise ParameterError(name, 'need at least one value')
    return vals


def int_in_range(value: int, name: str, lo: int, hi: int) -> int:
    """``value`` as an int, or ParameterError naming ``name`` if outside [lo, hi]."""
    if value is None or not lo <= int(value) <= hi:
        raise ParameterError(name, f'{value!r} is outside the allowed range [{lo}, {hi}]')
    return int(value)


def _check_harmonics_elements(args):
    int_in_range(args.harmonics, '--harmonics', 1, 200)
    int_in_range(args.elements, '--elements', 12, 4000)


def _emit(args, data: dict, text: str):
    if getattr(args, 'json', False):
        print(json.dumps(_jsonable(data)))
    else:
        print(text)


def cmd_compare(args):
    p = _params(args)
    ob = _omega_bar_ok(p, args.omega_bar, '--omega-bar')
    _check_harmonics_elements(args)
    int_in_range(args.modes, '--modes', 1, 30)
    data = compare_frequencies(p.with_omega_bar(ob), args.modes, args.harmonics, args.elements,
                               args.axial_jump)
    rows = [f'omega_bar = {ob:g} rad/s; Galerkin n = {args.harmonics}, FEM N = {args.elements}, '
            f'exact ({args.axial_jump} axial jump)',
            f'{"mode":>4} {"exact":>11} {"galerkin":>11} {"rel.err":>10} {"fem":>11} {"rel.err":>10}  rad/s']
    for m in data['modes']:
        rows.append(f'{m["mode"]:4d} {m["exact"]:11.4f} {m["galerkin"]:11.4f} {m["rel_error_galerkin"]:+10.2e} '
                    f'{m["fem"]:11.4f} {m["rel_error_fem"]:+10.2e}')
    _emit(args, data, '\n'.join(rows))


def shapes_json(shapes: list[ModeShape]) -> dict:
    """JSON of mode shapes (``tire-ride shapes``, ``tire-ride modes --shapes``): a common phi grid
    (rad, phi = pi at the road) and per mode omega, U, V (as [re, im]), Z_u, X_u, Z_s."""
    return {'normalization': 'max |U| = 1, U = +1 there', 'time_dependence': 'exp(+j omega t)',
            'phi': shapes[0].phi, 'modes': [s.to_json(i + 1) for i, s in enumerate(shapes)]}


def shapes_text(shapes: list[ModeShape]) -> list[str]:
    """One line per mode: omega and the hub and body amplitudes (Z_u, X_u, Z_s, Z_s/Z_u)."""
    text = []
    for i, s in enumerate(shapes):
        ratio = _c(s.Z_s / s.Z_u) if abs(s.Z_u) > 1e-9 else 'n/a (Z_u = 0)'
        text.append(f'{i + 1:3d} omega = {s.omega:10.4f} rad/s  Z_u = {_c(s.Z_u)}  X_u = {_c(s.X_u)}  '
                    f'Z_s = {_c(s.Z_s)}  Z_s/Z_u = {ratio}')
    return text


def cmd_shapes(args):
    p = _params(args)
    ob = _omega_bar_ok(p, args.omega_bar, '--omega-bar')
    if args.method not in METHODS:
        raise ParameterError('--method', f'{args.method!r} is not allowed; allowed: {", ".join(METHODS)}')
    if args.harmonics is not None and args.method != 'galerkin':
        raise ParameterError('--harmonics', 'applies to --method galerkin only')
    if args.elements is not None and args.method != 'fem':
        raise ParameterError('--elements', 'applies to --method fem only')
    n = int_in_range(40 if args.harmonics is None else args.harmonics, '--harmonics', 1, 200)
    ne = int_in_range(144 if args.elements is None else args.elements, '--elements', 12, 4000)
    k = int_in_range(args.modes, '--modes', 1, 30)
    pts = int_in_range(args.points, '--points', 3, 100001)
    shapes = mode_shapes(p.with_omega_bar(ob), args.method, k, n, ne, pts, args.axial_jump)
    data = {'method': args.method, 'omega_bar': ob, **shapes_json(shapes)}
    if args.method == 'galerkin':
        data['harmonics'] = n
    if args.method == 'fem':
        data['elements'] = ne
    if args.method == 'exact':
        data['axial_jump'] = args.axial_jump
    text = [f'{args.method} mode shapes, omega_bar = {ob:g} rad/s (max |U| = 1); '
            'use --json for U(phi), V(phi)'] + shapes_text(shapes)
    _emit(args, data, '\n'.join(text))


def _figure_from_args(args) -> FigureData:
    name = args.figure
    if name == 'ring-bifurcation':
        p = _params(args)
        ob = _float_list(args.omega_bars, '--omega-bars') if args.omega_bars else None
        if ob is not None:
            ob = [_omega_bar_ok(p, w, '--omega-bars') for w in ob]
        nmax = int_in_range(args.max_n, '--max-n', 0, 40)
        return ring_bifurcation_data(p.tire, ob, range(nmax + 1), args.split)
    if name == 'galerkin-convergence':
        p = _params(args)
        ob = _omega_bar_ok(p, args.omega_bar, '--omega-bar')
        nmax = int_in_range(args.max_harmonics, '--max-harmonics', 1, 100)
        k = int_in_range(args.modes, '--modes', 1, 30)
        return galerkin_convergence_data(p.with_omega_bar(ob), range(1, nmax + 1), k, args.reference,
                                         args.axial_jump)
    if name == 'campbell':
        p = _params(args)
        _check_harmonics_elements(args)
        ob = [_omega_bar_ok(p, w, '--omega-bars') for w in _float_list(args.omega_bars, '--omega-bars')]
        k = int_in_range(args.modes, '--modes', 1, 30)
        return campbell_data(p, args.method, ob, k, args.harmonics, args.elements, args.axial_jump)
    if name == 'method-comparison':
        p = _params(args)
        _check_harmonics_elements(args)
        ob = [_omega_bar_ok(p, w, '--omega-bars') for w in _float_list(args.omega_bars, '--omega-bars')]
        k = int_in_range(args.modes, '--modes', 1, 30)
        return method_comparison_data(p, ob, k, args.harmonics, args.elements, args.axial_jump)
    if name == 'mode-shapes':
        p = _params(args)
        _check_harmonics_elements(args)
        ob = _omega_bar_ok(p, args.omega_bar, '--omega-bar')
        k = int_in_range(args.modes, '--modes', 1, 12)
        return mode_shapes_data(p.with_omega_bar(ob), args.method, k, args.harmonics, args.elements,
                                args.axial_jump)
    if name == 'response-psd':
        p = _params(args)
        int_in_range(args.harmonics, '--harmonics', 1, 200)
        ob = _float_list(args.omega_bars, '--omega-bars')
        if args.eta is not None and not (math.isfinite(args.eta) and args.eta >= 0):
            raise ParameterError('--eta', f'{args.eta!r} must be a finite number >= 0 (s)')
        return response_psd_data(p, args.signal, ob, args.units, args.convention, args.harmonics, args.eta,
                                 args.road, int_in_range(args.points, '--points', 50, 200000))
    if name == 'comfort-spectra':
        p = _params(args)
        speeds = _float_list(args.speeds, '--speeds')
        for v in speeds:
            if not (math.isfinite(v) and v > 0):
                raise ParameterError('--speeds', f'{v!r} must be a speed > 0 m/s')
        return comfort_spectra_data(p, speeds, args.eta, args.road)
    raise ParameterError('NAME', f'{name!r} is not a figure; allowed: {", ".join(FIGURES)}')


def _check_out(out) -> Path | None:
    if out is None:
        return None
    out = Path(out)
    if out.suffix.lower() not in ('.png', '.svg', '.pdf'):
        raise ParameterError('--out', f'{str(out)!r}: the file name must end in .png, .svg or .pdf')
    if out.exists() and out.is_dir():
        raise ParameterError('--out', f'{str(out)!r} is a directory')
    return out


def cmd_plot(args):
    out = _check_out(args.out)
    if out is None and not args.json:
        raise ParameterError('--out', 'give the image file to write (FILE.png) or --json for the data')
    int_in_range(args.dpi, '--dpi', 10, 1200)
    fig = _figure_from_args(args)
    if out is not None:
        try:
            render(fig, out, dpi=args.dpi)
        except OSError as exc:
            raise ParameterError('--out', f'cannot write {str(out)!r}: {exc.strerror or exc}') from None
    if args.json:
        print(json.dumps(fig.to_json()))
    else:
        print(f'wrote {out}' + ''.join(f'\nnote: {n}' for n in fig.notes))


def register(sub, common):
    """Add ``compare``, ``shapes`` and ``plot`` to the ``tire-ride`` subparsers."""
    p = common(sub.add_parser('compare', help='exact vs Galerkin vs FEM natural frequencies (Fig. 5.3)'))
    p.add_argument('--omega-bar', type=float, default=0.0, help='tire angular velocity, rad/s')
    p.add_argument('--harmonics', type=int, default=40, help='Galerkin harmonics n (default 40)')
    p.add_argument('--elements', type=int, default=144, help='finite elements N (default 144)')
    p.add_argument('--modes', type=int, default=11, help='number of modes (default 11)')
    p.add_argument('--axial-jump', choices=AXIAL_JUMPS, default='printed',
                   help='exact solution: cut condition (5.6) as printed or with the momentum flux')
    p.set_defaults(func=cmd_compare)

    p = common(sub.add_parser('shapes', help='mode shapes U(phi), V(phi), Z_u, X_u, Z_s (Figs. 5.4-5.13)'))
    p.add_argument('--method', choices=METHODS, default='exact')
    p.add_argument('--omega-bar', type=float, default=0.0, help='tire angular velocity, rad/s')
    p.add_argument('--harmonics', type=int, default=None, help='Galerkin harmonics n (default 40)')
    p.add_argument('--elements', type=int, default=None, help='finite elements N (default 144)')
    p.add_argument('--modes', type=int, default=4, help='number of modes k (default 4)')
    p.add_argument('--points', type=int, default=361,
                   help='phi grid points on [-pi, pi] (FEM: at least this many, on its elements)')
    p.add_argument('--axial-jump', choices=AXIAL_JUMPS, default='printed', help='exact solution: form of (5.6)')
    p.set_defaults(func=cmd_shapes)

    plot = sub.add_parser('plot', help='thesis figures as PNG (' + ', '.join(FIGURES) + ')')
    figs = plot.add_subparsers(dest='figure', required=True, metavar='NAME')

    def fig_parser(name, help_text):
        q = common(figs.add_parser(name, help=help_text, description=help_text))
        q.add_argument('--out', type=Path, default=None, help='image file to write (.png, .svg, .pdf)')
        q.add_argument('--dpi', type=int, default=110)
        q.set_defaults(func=cmd_plot)
        return q

    q = fig_parser('ring-bifurcation', 'center-fixed ring frequencies vs omega_bar, both frames (Figs. 2.2-2.5)')
    q.add_argument('--omega-bars', default=None, help='comma-separated omega_bar values (default 0:2:120)')
    q.add_argument('--max-n', type=int, default=10, help='harmonics n = 0..max-n (default 10)')
    q.add_argument('--split', type=float, default=2000.0, help='panel split frequency, rad/s')

    q = fig_parser('galerkin-convergence', 'Galerkin frequencies vs number of harmonics (Figs. 4.2-4.5)')
    q.add_argument('--omega-bar', type=float, default=0.0, help='tire angular velocity, rad/s')
    q.add_argument('--max-harmonics', type=int, default=20, help='n = 1..max (default 20)')
    q.add_argument('--modes', type=int, default=11)
    q.add_argument('--reference', choices=('exact', 'last'), default='exact',
                   help="normalise by the exact solution or by the largest n (the thesis's choice)")
    q.add_argument('--axial-jump', choices=AXIAL_JUMPS, default='consistent',
                   help='exact reference at omega_bar > 0: consistent (the Galerkin limit) or printed')

    q = fig_parser('campbell', 'hybrid natural frequencies vs omega_bar (Fig. 5.2)')
    q.add_argument('--method', choices=METHODS, default='galerkin')
    q.add_argument('--omega-bars', default=','.join(str(w) for w in range(0, 121, 10)),
                   help='comma-separated omega_bar values, rad/s (default 0,10,...,120)')
    q.add_argument('--modes', type=int, default=11)
    q.add_argument('--harmonics', type=int, default=40)
    q.add_argument('--elements', type=int, default=144)
    q.add_argument('--axial-jump', choices=AXIAL_JUMPS, default='printed')

    q = fig_parser('method-comparison', 'Galerkin and FEM frequencies / exact (Fig. 5.3)')
    q.add_argument('--omega-bars', default='0,100', help='one panel per value (default 0,100)')
    q.add_argument('--modes', type=int, default=11)
    q.add_argument('--harmonics', type=int, default=40)
    q.add_argument('--elements', type=int, default=144)
    q.add_argument('--axial-jump', choices=AXIAL_JUMPS, default='printed')

    q = fig_parser('mode-shapes', 'polar plots of U and V of the first modes (Figs. 5.4-5.13)')
    q.add_argument('--method', choices=METHODS, default='exact')
    q.add_argument('--omega-bar', type=float, default=0.0)
    q.add_argument('--modes', type=int, default=4)
    q.add_argument('--harmonics', type=int, default=40)
    q.add_argument('--elements', type=int, default=144)
    q.add_argument('--axial-jump', choices=AXIAL_JUMPS, default='printed')

    q = fig_parser('response-psd', 'response PSDs for several speeds, hybrid beside 2-DOF (Figs. 6.2-6.12)')
    q.add_argument('--signal', choices=PSD_SIGNALS, default='T_z')
    q.add_argument('--units', choices=('rad/s', 'Hz'), default='rad/s')
    q.add_argument('--omega-bars', default='20,40,60,80,100', help='comma-separated omega_bar values, rad/s')
    q.add_argument('--convention', choices=('physical', 'thesis'), default='physical',
                   help='one-sided G_r (physical) or the two-sided S_r of eq. (6.16) (thesis)')
    q.add_argument('--eta', type=float, default=None,
                   help='tire damping tire.eta, s (default: that of config/ride.yaml; 0 = the thesis tire)')
    q.add_argument('--harmonics', type=int, default=20,
                   help='Galerkin harmonics of the hybrid FRF (default 20; tire-ride response uses 40)')
    q.add_argument('--road', default='thesis', help="'thesis' (eq. 6.16) or iso8608:A .. iso8608:H")
    q.add_argument('--points', type=int, default=1500, help='log-spaced base grid points (plus pole points)')

    q = fig_parser('comfort-spectra', 'body acceleration PSD, unweighted and ISO 2631-1 Wk-weighted')
    q.add_argument('--speeds', default='12.8,19.2,32', help='comma-separated speeds, m/s')
    q.add_argument('--eta', type=float, default=None, help='tire damping, s (default: config/ride.yaml)')
    q.add_argument('--road', default='thesis', help="'thesis' (eq. 6.16) or iso8608:A .. iso8608:H")
