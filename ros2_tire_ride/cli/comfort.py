"""``tire-ride comfort | road``: ISO 2631-1 ride comfort over a road, and road inspection.

``comfort`` drives the hybrid model (``--params``, default config/ride.yaml:
the tire with tread-band damping) at ``--speed`` over the road of the road
publisher (:func:`~ros2_tire_ride.model.road_events.road_from_values`: the
synthesized random road, or a measured ``--profile``, plus ``--events``) with
:func:`~ros2_tire_ride.model.hybrid.simulate_road`, and evaluates the body
acceleration after ISO 2631-1 (:func:`~ros2_tire_ride.model.comfort.evaluate_comfort`).
The evaluation window is ``t in [0, duration)`` with the wheel at ``x = v t``,
after ``--settle`` seconds (x < 0) that are driven but not evaluated.  For a
random road the frequency-domain a_w (:func:`~ros2_tire_ride.model.statistics.predicted_a_w`)
is printed beside the measured one with the statistical bound 1 / (2 sqrt(B_e T)).

``road`` shows elevation against distance and the Welch PSD against the
ISO 8608 class lines (:func:`~ros2_tire_ride.model.road.road_psd_estimate`);
``--out FILE.png`` draws :func:`~ros2_tire_ride.figures.road.road_figure`.
"""
from __future__ import annotations

import math

import numpy as np

from ..model.parameters import ParameterError, validate_value
from .common import add_common, check_image_out, float_in_range, load_values, path_arg, print_json, to_jsonable

__all__ = ['register', 'run_comfort', 'run_road', 'road_options', 'road_values', 'build_road', 'road_description']

DEFAULT_DURATION_S = 60.0
DEFAULT_SETTLE_S = 5.0
MAX_DURATION_S = 3600.0
MIN_DURATION_S = 1.0          # s: the running r.m.s. window of the MTVV (ISO 2631-1 6.3.1)


# ---------------------------------------------------------------------------- the road of the options

#: the option of each road.* parameter it overrides
ROAD_OPTIONS = {'road.model': '--road', 'road.seed': '--seed', 'road.events': '--events',
                'road.profile_csv': '--profile', 'road.profile_mode': '--profile-mode',
                'road.profile_interpolation': '--interpolation'}


def road_values(values: dict, args) -> dict:
    """road.* values of the file (``values``), each replaced by its option when given (validated).

    ``--road`` other than none replaces the file's measured profile (road.profile_csv) as well;
    ``--profile`` goes with no ``--road`` or ``--road none``.
    """
    from ..model.road import road_model_name
    out = dict(values)
    road = getattr(args, 'road', None)
    profile = getattr(args, 'profile', None)
    if road is not None:
        out['road.model'] = road_model_name(road, '--road')
        if profile is not None and out['road.model'] != 'none':
            raise ParameterError('--profile', 'a measured profile replaces the synthesized road; '
                                 'drop --road (or give --road none)')
        if out['road.model'] != 'none':
            out['road.profile_csv'] = ''
    if getattr(args, 'seed', None) is not None:
        try:
            out['road.seed'] = validate_value('road.seed', args.seed)
        except ParameterError as exc:
            raise exc.renamed('--seed') from None
    if getattr(args, 'events', None) is not None:
        out['road.events'] = args.events
    if profile is not None:
        out['road.profile_csv'] = str(profile)
    if getattr(args, 'profile_mode', None) is not None:
        out['road.profile_mode'] = args.profile_mode
    if getattr(args, 'interpolation', None) is not None:
        out['road.profile_interpolation'] = args.interpolation
    # an option of a road that is not driven is refused, not ignored
    for opt in ('profile_mode', 'interpolation'):
        if getattr(args, opt, None) is not None and not out['road.profile_csv']:
            raise ParameterError('--' + opt.replace('_', '-'), 'applies to a measured profile (--profile or '
                                 'road.profile_csv)')
    if getattr(args, 'seed', None) is not None and (out['road.profile_csv'] or out['road.model'] == 'none'):
        raise ParameterError('--seed', 'applies to a synthesized road (--road other than none, no profile)')
    return out


def road_names(args) -> dict:
    """road.* name -> what a refusal of it names: the option if given, else the parameter (of --params)."""
    return {name: opt if getattr(args, opt[2:].replace('-', '_'), None) is not None else name
            for name, opt in ROAD_OPTIONS.items()}


def build_road(rv: dict, names: dict | None = None):
    """(road, base, events, psd) of the road values; ``base`` None = flat, ``psd`` None unless synthesized.

    ``names`` (:func:`road_names`): the option or parameter a refusal names (default the options).
    """
    from ..model.road import road_psd_from_model
    from ..model.road_events import RoadWithEvents, parse_events, road_from_values
    names = names or ROAD_OPTIONS
    parse_events(rv['road.events'], name=names['road.events'])   # refused under the name it came by
    road = road_from_values(rv)
    base, events = (road.base, list(road.events)) if isinstance(road, RoadWithEvents) else (road, [])
    psd = None
    if not rv['road.profile_csv'] and rv['road.model'] != 'none':
        psd = road_psd_from_model(rv['road.model'])
    if base is None and not events:
        raise ParameterError(names['road.model'], "'none' (a flat road) needs --events or --profile "
                             '(or road.events / road.profile_csv in --params)')
    return road, base, events, psd


def start_option(args) -> float | None:
    """``--start`` (m): None, or a finite distance within the road's range of distances."""
    from ..model.road_events import MAX_EVENT_POSITION_M as lim
    start = getattr(args, 'start', None)
    return None if start is None else float_in_range(start, '--start', -lim, lim, allow_lo=True)


def road_description(base, rv):
    if base is None:
        return {'kind': 'flat'}
    if hasattr(base, 'describe'):
        return base.describe()
    return {'kind': 'synthesized', 'model': rv['road.model'], 'psd': base.psd.name, 'seed': base.seed,
            'length_m': base.length_m, 'dx_m': base.dx_m, 'n_min': base.n_min, 'n_max': base.n_max}


def _drive_warnings(base, events, x0: float, x1: float) -> list[str]:
    """What of the drive over [x0, x1] m is not the road the user gave: flat past a stop-mode profile,
    events never reached."""
    out = []
    if base is not None and getattr(base, 'mode', None) == 'stop':
        flat = max(0.0, base.start_m - x0) + max(0.0, x1 - base.end_m)
        if flat > 0:
            out.append(f'the drive covers {x0:g}..{x1:g} m but the profile {base.start_m:g}..{base.end_m:g} m '
                       f'(stop mode): {flat:.4g} m ({100 * flat / (x1 - x0):.3g} %) of it is flat road at the '
                       'end elevations; shorten --duration, or give --profile-mode loop')
    for e in events:
        if e.position_m >= x1 or e.end_m <= x0:
            out.append(f'event {e.spec()} lies outside the drive ({x0:g}..{x1:g} m): it is never driven over')
    return out


# ---------------------------------------------------------------------------- tire-ride comfort

def run_comfort(args) -> dict:
    """Everything ``tire-ride comfort`` reports, as a JSON-ready dict."""
    from ..model.comfort import evaluate_comfort
    from ..model.hybrid import HybridModel, simulate_road
    from ..model.road_events import resolution_warnings
    from ..model.statistics import predicted_a_w, prediction_band_hz, weighted_prediction_psd

    path, values = load_values(args, 'ride.yaml')
    speed = float(values['speed']) if args.speed is None else args.speed
    try:
        speed = validate_value('speed', speed)
    except ParameterError as exc:
        raise exc.renamed('--speed') from None
    if speed <= 0:
        raise ParameterError('--speed', f'{speed:g} m/s: the ride needs a forward speed > 0 (allowed (0, 100] m/s)')
    # at least the 1 s of ISO 2631-1's running r.m.s. (MTVV): shorter, a_w came from one sample (or, below
    # one integration step, an IndexError)
    duration = float_in_range(args.duration, '--duration', MIN_DURATION_S, MAX_DURATION_S, allow_lo=True)
    settle = float_in_range(args.settle, '--settle', 0.0, 600.0, allow_lo=True)
    rv = road_values(values, args)
    road, base, events, psd = build_road(rv, road_names(args))
    model = HybridModel.from_values(values, speed)
    p = model.params
    fs = float(values['model.integration_rate'])
    warnings = resolution_warnings(events, speed, fs)
    warnings += _drive_warnings(base, events, -speed * settle, speed * duration)
    if p.tire.eta == 0:
        warnings.append('tire.eta = 0: the ring modes are undamped and ring on in a_s '
                        '(use config/ride.yaml or set tire.eta > 0)')
    if base is not None and getattr(base, 'join_slope', None) is not None and abs(base.join_slope) > 0.05:
        warnings.append(f'profile loop join has a mean slope of {base.join_slope:.3g} m/m '
                        '(last and first elevations differ); set a longer join or close the loop')

    sim = simulate_road(model, road, speed, fs, duration, settle)
    names, y, n0 = sim['names'], sim['y'], sim['n0']
    col = {k: y[n0:, names.index(k)] for k in ('a_s', 'Z_s', 'T_z')}
    metrics = evaluate_comfort(y[:, names.index('a_s')], fs, skip=n0)
    a_s = col['a_s']
    out = {
        'command': 'comfort',
        'params': str(path),
        'speed_m_s': speed,
        'omega_bar_rad_s': p.omega_bar,
        'integration_rate_hz': fs,
        'harmonics': model.harmonics,
        'duration_s': duration,
        'settle_s': settle,
        'weighting': 'Wk',
        'road': road_description(base, rv),
        'events': [e.describe() for e in events],
        'metrics': metrics.as_dict(),
        'response': {'a_s_rms': float(np.sqrt(np.mean(a_s ** 2))), 'a_s_peak': float(np.max(np.abs(a_s))),
                     'Z_s_peak_m': float(np.max(np.abs(col['Z_s']))),
                     'T_z_peak_N': float(np.max(np.abs(col['T_z'])))},
        'random_road': None,
        'warnings': warnings,
    }
    if psd is not None:
        band = prediction_band_hz(speed, base.n_min, base.n_max, fs)
        pred = predicted_a_w(model.modal, psd, speed, band)
        if events:
            sim_b = simulate_road(model, base, speed, fs, duration, settle)
            measured = evaluate_comfort(sim_b['y'][:, names.index('a_s')], fs, skip=n0).a_w
        else:
            measured = metrics.a_w
        f, g = weighted_prediction_psd(model.modal, psd, speed, band)
        df = f[1] - f[0]
        be = (g.sum() * df) ** 2 / (g ** 2).sum() / df
        out['random_road'] = {
            'model': rv['road.model'], 'psd': psd.name, 'seed': base.seed,
            'band_hz': [band[0], band[1]],
            'a_w_predicted': pred,
            'a_w_measured': measured,
            'ratio_measured_to_predicted': measured / pred if pred > 0 else float('nan'),
            'statistical_bandwidth_hz': be,
            'relative_std_a_w': 0.5 / math.sqrt(be * duration),
            'measured_is_random_road_only': bool(events),
        }
    return to_jsonable(out)


def _fmt(v, spec='.4g'):
    return 'n/a' if v is None else format(v, spec)


def cmd_comfort(args):
    data = run_comfort(args)
    if args.json:
        print_json(data)
        return 0
    m = data['metrics']
    lines = [
        f"hybrid model at {data['speed_m_s']:g} m/s, {data['duration_s']:g} s evaluated "
        f"(after {data['settle_s']:g} s settling), a_s at {data['integration_rate_hz']:g} Hz, Wk",
        f"road: {data['road'].get('kind')}" + (f" {data['road'].get('psd')}, seed {data['road'].get('seed')}"
                                              if data['road'].get('kind') == 'synthesized' else
                                              f" {data['road'].get('source', '')}"),
    ]
    for e in data['events']:
        lines.append(f"event: {e['kind']} at {e['position_m']:g} m, height {e['height_m']:g} m, "
                     f"length {e['length_m']:g} m")
    lines += [
        f"a_w (r.m.s., eq. 1)      {_fmt(m['a_w'])} m/s^2",
        f"MTVV (eq. 4, tau 1 s)    {_fmt(m['mtvv'])} m/s^2   MTVV/a_w {_fmt(m['mtvv_ratio'], '.3g')}"
        f"{'  > 1.5' if m['mtvv_ratio_exceeded'] else ''}",
        f"VDV (eq. 5)              {_fmt(m['vdv'])} m/s^1.75 VDV/(a_w T^1/4) {_fmt(m['vdv_ratio'], '.3g')}"
        f"{'  > 1.75' if m['vdv_ratio_exceeded'] else ''}",
        f"crest factor             {_fmt(m['crest_factor'], '.3g')}{'  > 9' if m['crest_factor_exceeded'] else ''}",
        'basic method sufficient  ' + ('yes' if m['basic_method_sufficient'] else
                                       'no (use MTVV / VDV, ISO 2631-1 6.3)'),
        'comfort (Annex C)        ' + (' / '.join(m['reactions']) or 'n/a'),
    ]
    rr = data['random_road']
    if rr:
        lines.append(f"random road: a_w predicted {rr['a_w_predicted']:.4g} m/s^2 (frequency domain, "
                     f"{rr['band_hz'][0]:.3g}-{rr['band_hz'][1]:.4g} Hz), measured "
                     f"{rr['a_w_measured']:.4g} m/s^2"
                     + (' (random road alone)' if rr['measured_is_random_road_only'] else '')
                     + f", ratio {rr['ratio_measured_to_predicted']:.4f} "
                     f"(1-sigma statistical bound {rr['relative_std_a_w']:.2%})")
    lines += [f'warning: {w}' for w in data['warnings']]
    print('\n'.join(lines))
    return 0


# ---------------------------------------------------------------------------- tire-ride road

def _span(args, base, events):
    """(start, span) of the distances shown, m."""
    given_start = start_option(args)
    if args.length is not None:
        start, span = given_start or 0.0, float_in_range(args.length, '--length', 0.0, 1e6)
    elif base is not None and hasattr(base, 'distance_m'):
        start, span = base.start_m, base.end_m - base.start_m
        if events:
            start = min(start, min(e.position_m for e in events) - 1.0)
            span = max(base.end_m, max(e.end_m for e in events) + 1.0) - start
    elif events:
        start = min(e.position_m for e in events) - 2.0
        span = max(e.end_m for e in events) + 2.0 - start
    else:
        start, span = 0.0, min(200.0, base.length_m)
    if given_start is not None:
        start = given_start
    return start, span


def _default_dx(base, events, span):
    """The elevation plot's spacing: the road's own (its grid, a profile's smallest), finer near events."""
    if base is not None and hasattr(base, 'dx_m'):
        dx = base.dx_m
    elif base is not None:
        dx = float(np.min(np.diff(base.distance_m)))
    else:
        dx = span / 4000.0
    if events:
        dx = min(dx, min(e.shortest_feature_m for e in events) / 8.0)
    return dx


def run_road(args) -> tuple[dict, dict]:
    """(report dict, plot data) of ``tire-ride road``."""
    from ..model.road import road_psd_estimate
    path, values = load_values(args, 'ride.yaml')
    rv = road_values(values, args)
    road, base, events, psd = build_road(rv, road_names(args))
    start, span = _span(args, base, events)
    dx = float_in_range(_default_dx(base, events, span) if args.dx is None else args.dx, '--dx', 0.0, 1e3)
    if args.dx is not None and dx > span:            # (one point, "r.m.s. 0")
        raise ParameterError('--dx', f'{dx:g} m is longer than the {span:g} m of road shown: allowed (0, {span:g}] m')
    npts = int(math.floor(span / dx)) + 1
    if npts > 5_000_000:
        raise ParameterError('--dx', f'{dx:g} m over {span:g} m gives {npts} points (> 5e6); coarsen it')
    x = start + dx * np.arange(npts)
    z, s = road.evaluate(x)
    report = {
        'command': 'road',
        'params': str(path),
        'road': road_description(base, rv),
        'events': [e.describe() for e in events],
        'span_m': [float(x[0]), float(x[-1])],
        'dx_m': dx,
        'elevation': {'min_m': float(np.min(z)), 'max_m': float(np.max(z)),
                      'rms_m': float(np.sqrt(np.mean((z - np.mean(z)) ** 2))),
                      'max_abs_slope': float(np.max(np.abs(s)))},
        'psd': None,
        'warnings': [],
    }
    plot = {'x': x, 'z': z, 'psd': None}
    # PSD: the whole synthesized period (on its own grid) or the measured profile
    if psd is not None:
        zz = road.evaluate(base.x_grid)[0] if events else base.z
        band = (base.n_min, base.n_max)
        est = road_psd_estimate(zz, base.dx_m)
        nb = np.array(est['third_octave_n'])
        report['psd'] = {
            'source': 'synthesized road, one period' + (' with the events' if events else ''),
            'band_cycle_per_m': list(band), 'segment_samples': est['segment_samples'],
            'resolution_cycle_per_m': est['resolution_cycle_per_m'],
            'third_octave_n': est['third_octave_n'], 'third_octave_G_d': est['third_octave_G_d'],
            'model_G_d': (psd.G_d(nb) if nb.size else nb).tolist(),
            'variance_m2': float(np.var(zz)), 'model_variance_m2': psd.variance(*band),
            'G_d0_fit_w2': est['G_d0_fit_w2'], 'waviness_fit': est['waviness_fit'],
            'model_G_d0': psd.G_d0, 'model_waviness': psd.w,
            'iso8608_class': est['iso8608_class'],
        }
        plot['psd'] = (est, psd, band)
    elif base is not None:
        dxm = float(np.min(np.diff(base.distance_m)))
        xg = base.start_m + dxm * np.arange(int(math.floor((base.end_m - base.start_m) / dxm)) + 1)
        zz = road.evaluate(xg)[0]
        if zz.size >= 64:
            est = road_psd_estimate(zz, dxm)
            report['psd'] = {
                'source': 'measured profile resampled at its smallest spacing' + (' with the events' if events else ''),
                'segment_samples': est['segment_samples'],
                'resolution_cycle_per_m': est['resolution_cycle_per_m'],
                'third_octave_n': est['third_octave_n'], 'third_octave_G_d': est['third_octave_G_d'],
                'G_d0_fit_w2': est['G_d0_fit_w2'], 'waviness_fit': est['waviness_fit'],
                'iso8608_class': est['iso8608_class'],
            }
            plot['psd'] = (est, None, None)
        else:
            report['warnings'].append(f'profile too short for a PSD ({zz.size} samples < 64)')
    return to_jsonable(report), plot


def cmd_road(args):
    from ..figures.core import render
    from ..figures.road import road_figure
    out = check_image_out(args.out, suffixes=('.png',))
    report, plot = run_road(args)
    if out is not None:
        render(road_figure(report, plot), out)
        report['out'] = str(out)
    if args.json:
        print_json(report)
        return 0
    e = report['elevation']
    lines = [f"road: {report['road'].get('kind')}, span {report['span_m'][0]:g}..{report['span_m'][1]:g} m "
             f"at dx {report['dx_m']:.4g} m",
             f"elevation: min {e['min_m']:.4g} m, max {e['max_m']:.4g} m, r.m.s. {e['rms_m']:.4g} m, "
             f"max |slope| {e['max_abs_slope']:.4g}"]
    for ev in report['events']:
        lines.append(f"event: {ev['kind']} at {ev['position_m']:g} m, height {ev['height_m']:g} m, "
                     f"length {ev['length_m']:g} m, max slope {ev['max_slope']:.3g}")
    p = report['psd']
    if p:
        if 'model_variance_m2' in p:
            lines.append(f"variance {p['variance_m2']:.4g} m^2 (model {p['model_variance_m2']:.4g} m^2 over "
                         f"{p['band_cycle_per_m'][0]:g}-{p['band_cycle_per_m'][1]:g} cycle/m)")
        if p['G_d0_fit_w2'] is not None:
            lines.append(f"fitted G_d(0.1) = {p['G_d0_fit_w2']:.4g} m^3 (waviness 2), waviness "
                         f"{p['waviness_fit']:.3g}: ISO 8608 class {p['iso8608_class']}")
    if 'out' in report:
        lines.append(f"wrote {report['out']}")
    lines += [f'warning: {w}' for w in report['warnings']]
    print('\n'.join(lines))
    return 0


# ---------------------------------------------------------------------------- parsers

def road_options(p):
    p.add_argument('--road', default=None,
                   help="random road: thesis (eq. 6.16), an ISO 8608 class (C or iso8608:C) or none (flat); "
                        "default: road.model")
    p.add_argument('--seed', type=int, default=None, help='road synthesis seed (default: road.seed)')
    p.add_argument('--events', default=None,
                   help='discrete events kind@position:height:length[:ramp],... (m), kinds bump, pothole, '
                        "cleat, step; e.g. bump@50:0.05:0.5,pothole@120:-0.04:0.8; default: road.events, '' "
                        'for none')
    p.add_argument('--profile', type=path_arg, default=None,
                   help='measured profile CSV (docs/road_profile_csv.md); replaces the random road; '
                        'default: road.profile_csv')
    p.add_argument('--profile-mode', choices=('stop', 'loop'), default=None,
                   help='after the profile ends: hold the last elevation (stop) or repeat it (loop); '
                        'default: road.profile_mode')
    p.add_argument('--interpolation', choices=('spline', 'pchip'), default=None,
                   help='profile interpolation: C2 cubic spline, or monotone PCHIP for step-like data; '
                        'default: road.profile_interpolation')


def register(sub):
    """Add ``comfort`` and ``road`` to the ``tire-ride`` subparsers."""
    p = add_common(sub.add_parser(
        'comfort', help='ISO 2631-1 ride comfort of the hybrid model over a road (a_w, MTVV, VDV)',
        description='Simulate the hybrid model over a random road / measured profile / events, weight the '
                    'body acceleration with Wk and evaluate ISO 2631-1.'), 'ride.yaml')
    p.add_argument('--speed', type=float, default=None, help='forward speed, m/s (default: speed)')
    road_options(p)
    p.add_argument('--duration', type=float, default=DEFAULT_DURATION_S, help='evaluated time, s')
    p.add_argument('--settle', type=float, default=DEFAULT_SETTLE_S,
                   help='settling time before the evaluation (x < 0), s')
    p.set_defaults(func=cmd_comfort)

    p = add_common(sub.add_parser(
        'road', help='inspect a road: elevation vs distance, PSD against the ISO 8608 class lines',
        description='Elevation and slope of the road (road.* values of --params, with the overrides '
                    'below), its Welch PSD and the ISO 8608 class.'), 'ride.yaml')
    road_options(p)
    p.add_argument('--start', type=float, default=None, help='first distance shown, m')
    p.add_argument('--length', type=float, default=None, help='distance span shown, m')
    p.add_argument('--dx', type=float, default=None, help='sample spacing of the elevation plot, m')
    p.add_argument('--out', type=path_arg, default=None, help='write a PNG figure')
    p.set_defaults(func=cmd_road)
