"""The figure of ``tire-ride bag estimate --plot``: the observer's contact force and road against the
truth, with the estimates' 2-sigma band.  Data only; :func:`~ros2_tire_ride.figures.core.render` draws it."""
from __future__ import annotations

import numpy as np

from .core import PALETTE, FigureData, Line, Panel

__all__ = ['estimate_figure']

#: (output, scale to the unit drawn, unit, what)
_SHOWN = (('T_z_lp', 1e-3, 'kN', 'vertical contact force T_z (low-passed)'),
          ('Z_r', 1e3, 'mm', 'road elevation Z_r'))


def estimate_figure(res, seconds: float | None = 4.0) -> FigureData:
    """T_z_lp and Z_r against time: the estimate, estimate +- 2 std, the smoothed estimate if computed, the
    live node's recorded estimate and the truth if the bag held them.
    ``res``: a :class:`~ros2_tire_ride.bag.estimate.BagEstimate`; ``seconds``: the last this many
    seconds (None: all)."""
    t = res.t_ns * 1e-9
    sl = slice(None) if seconds is None else slice(int(np.searchsorted(t, t[-1] - seconds)), None)
    panels = []
    for name, scale, unit, what in _SHOWN:
        y, s = res.values[name][sl] * scale, res.std[name][sl] * scale
        lines = [Line(t[sl], y, f'{name} estimate', {'lw': 0.9, 'color': PALETTE[0]}),
                 Line(t[sl], y + 2 * s, f'{name} +2 std', {'lw': 0.5, 'color': PALETTE[0], 'ls': ':'},
                      legend_text='estimate +- 2 std'),
                 Line(t[sl], y - 2 * s, f'{name} -2 std', {'lw': 0.5, 'color': PALETTE[0], 'ls': ':'},
                      legend_text='')]
        title = what
        if res.smoothed is not None:
            lines.append(Line(t[sl], res.smoothed['values'][name][sl] * scale, f'{name} smoothed',
                              {'lw': 0.9, 'color': PALETTE[2]}, legend_text='smoothed (RTS)'))
        rec = res.recorded
        if rec is not None:
            tr = rec['t_ns'] * 1e-9
            sr = slice(int(np.searchsorted(tr, t[sl][0])), int(np.searchsorted(tr, t[sl][-1], 'right')))
            lines.append(Line(tr[sr], rec['values'][name][sr] * scale, f'{name} recorded live',
                              {'lw': 0.9, 'color': PALETTE[1], 'ls': '--'},
                              legend_text=f"ride_observer_node, recorded live ({rec['max_rel_diff'].get(name, 0):.1g} "
                              'of the RMS from the above)'))
        if res.series:
            lines.append(Line(t[sl], res.series[name][sl] * scale, f'{name} truth',
                              {'lw': 0.9, 'color': PALETTE[3], 'alpha': 0.8}))
            key = 'T_z_band' if name == 'T_z_lp' else 'Z_r_band'
            title += f': error {res.truth[key]:.3g} % in 0.5-20 Hz'
        panels.append(Panel(lines, 'time (s)', f'{name} ({unit})', title))
    return FigureData('bag-estimate', f"{res.bag}: observer on {'+'.join(res.sensors)}, lag "
                      f'{res.lag * 1e3:g} ms, {res.rate:g} Hz', panels)
