"""``tire-ride iri``: the IRI (ASTM E1926) per segment and the ISO 8608 class of a road.

The road is any road of ``tire-ride road`` (``--profile``, ``--road``, ``--events``,
the ``road.*`` values of ``--params``).  A measured profile alone is taken at its
own samples (:func:`~ros2_tire_ride.model.roughness.profile_roughness` resamples
an irregular one at 25 mm and says so); any other road is sampled at ``--dx``
(25 mm) over ``--start`` .. ``--start + --length``.  ``tire-ride bag iri`` does
the same for a recorded ``road/profile`` stream.
"""
from __future__ import annotations

import math

import numpy as np

from ..model.parameters import ParameterError
from ..model.roughness import DEFAULT_RESAMPLE_DX, MAX_SEGMENTS, profile_roughness
from .comfort import build_road, road_description, road_names, road_options, road_values, start_option
from .common import add_common, emit, float_in_range, load_values

__all__ = ['register', 'roughness_report', 'road_samples', 'roughness_text']

MAX_SAMPLES = 40_000_000          # 1000 km at 25 mm


def _check_segments(args, start: float, end: float) -> None:
    """``--segment`` (if the command has it) in range, and at most MAX_SEGMENTS of them over start..end m."""
    if getattr(args, 'segment', None) is None:
        return
    seg = _segment(args)
    n = math.floor((end - start) / seg) + 1
    if n > MAX_SEGMENTS:
        raise ParameterError('--segment', f'{seg:g} m over {end - start:g} m of road is {n:.4g} segments; allowed '
                             f'at most {MAX_SEGMENTS:.0e}: lengthen --segment (to >= '
                             f'{(end - start) / (MAX_SEGMENTS - 1):.3g} m) or shorten the road')


def road_samples(args):
    """(x, z, description) of the road of the options; see the module docstring."""
    _, values = load_values(args, 'ride.yaml')
    default_segment(args, values)
    rv = road_values(values, args)
    road, base, events, _ = build_road(rv, road_names(args))
    given_start = start_option(args)
    own = base is not None and hasattr(base, 'distance_m') and not events
    if own and args.length is None and args.start is None and args.dx is None:
        x = np.asarray(base.distance_m, float)
        _check_segments(args, float(x[0]), float(x[-1]))
        return x, np.asarray(base.elevation_m, float), road_description(base, rv)
    dx = float_in_range(DEFAULT_RESAMPLE_DX if args.dx is None else args.dx, '--dx', 0.0, 1.0)
    if base is not None and hasattr(base, 'distance_m'):
        start, end = base.start_m, base.end_m
    elif events and base is None:
        start, end = min(e.position_m for e in events) - 20.0, max(e.end_m for e in events) + 20.0
    else:
        start, end = 0.0, float(rv['road.length'])
    if given_start is not None:
        start = given_start
    if args.length is not None:
        end = start + float_in_range(args.length, '--length', 0.0, 1e6)
    n = int(math.floor((end - start) / dx + 1e-9)) + 1
    if n > MAX_SAMPLES:
        raise ParameterError('--length', f'{end - start:g} m at --dx {dx:g} m is {n} samples (> {MAX_SAMPLES:.0e})')
    _check_segments(args, start, end)
    # a span with none of the road the user gave (IRI 0 of flat road, without a word): refused
    if base is not None and getattr(base, 'mode', None) == 'stop' and (start >= base.end_m or end <= base.start_m):
        raise ParameterError('--start', f'{start:g}..{end:g} m lies outside the profile {base.start_m:g}..'
                             f'{base.end_m:g} m (flat road at its end elevations there)')
    if base is None and events and not any(e.position_m < end and e.end_m > start for e in events):
        raise ParameterError('--start', f'{start:g}..{end:g} m holds none of the events (--road none: flat road)')
    x = start + dx * np.arange(n)
    z, _ = road.evaluate(x)
    desc = road_description(base, rv)
    if events:
        desc = {**desc, 'events': [e.spec() for e in events]}
    return x, np.asarray(z, float), desc


def roughness_report(result: dict, segment_m: float) -> dict:
    """The JSON of ``tire-ride iri`` from a :func:`profile_roughness` result."""
    iso = result['iso8608']
    out = {'iri_m_per_km': result['iri_m_per_km'], 'segment_m': segment_m,
           'start_m': result['start_m'], 'end_m': result['end_m'], 'dx_m': result['dx_m'],
           'resampled_dx_m': result['resampled_dx_m'], 'samples': result['n_samples'],
           'segments': [{k: s[k] for k in ('start_m', 'end_m', 'iri_m_per_km')} for s in result['segments']],
           'iso8608': None if iso is None else {
               'class': iso['class'], 'gd_n0_m3': iso['gd_n0_m3'], 'gd_n0_rel_se': iso['gd_n0_rel_se'],
               'waviness': iso['waviness'], 'waviness_se': iso['waviness_se'],
               'gd_n0_m3_free': iso['gd_n0_m3_free'], 'band_cycle_per_m': iso['band_cycle_per_m']}}
    if iso is None:
        out['iso8608_error'] = result['iso8608_error']
    return out


def roughness_text(rep: dict, what: str) -> str:
    lines = [f"{what}: IRI {rep['iri_m_per_km']:.4g} m/km over {rep['start_m']:g}..{rep['end_m']:.6g} m "
             f"(dx {rep['dx_m'] * 1e3:.4g} mm"
             + (", resampled from an irregular spacing)" if rep['resampled_dx_m'] else ')')]
    iso = rep['iso8608']
    if iso:
        lines.append(f"ISO 8608 class {iso['class']}: G_d(0.1) = {iso['gd_n0_m3']:.4g} m^3 "
                     f"(+- {100 * iso['gd_n0_rel_se']:.2g} %, waviness 2), fitted waviness {iso['waviness']:.3g} "
                     f"+- {iso['waviness_se']:.2g} over {iso['band_cycle_per_m'][0]:.3g}-"
                     f"{iso['band_cycle_per_m'][1]:.3g} cycle/m")
    else:
        lines.append(f"ISO 8608 class: not fitted ({rep.get('iso8608_error')})")
    lines.append(f"{'segment m':>21}  IRI m/km")
    lines += [f"{s['start_m']:10.6g}..{s['end_m']:<10.6g} {s['iri_m_per_km']:8.4g}" for s in rep['segments']]
    return '\n'.join(lines)


def _segment(args) -> float:
    return float_in_range(args.segment, '--segment', 0.0, 1e5)


def default_segment(args, values) -> None:
    """``--segment`` not given: the file's ``roughness.segment_length`` (the spectral node's), which was
    ignored for a fixed 100 m."""
    if hasattr(args, 'segment') and args.segment is None:
        args.segment = float(values['roughness.segment_length'])


def cmd_iri(args):
    x, z, desc = road_samples(args)
    seg = _segment(args)
    try:
        res = profile_roughness(x, z, seg)
    except ValueError as exc:
        raise ParameterError('--profile' if args.profile is not None else '--length', str(exc)) from None
    rep = {'road': desc, **roughness_report(res, seg)}
    emit(args, rep, roughness_text(rep, f"road {desc.get('kind')}"))


def cmd_bag_iri(args):
    from ..bag.roughness import bag_roughness
    _, values = load_values(args, 'ride.yaml')
    default_segment(args, values)
    seg = _segment(args)
    r = bag_roughness(args.bag, seg, args.topic)
    drives = [roughness_report(d, seg) for d in r['drives']]
    data = {'bag': str(args.bag), 'topic': r['topic'], **drives[0]}
    if len(drives) > 1:
        data['drives'] = drives
    text = '\n'.join(roughness_text(d, f"{args.bag} {r['topic']}" + (f' drive {i + 1}' if len(drives) > 1 else ''))
                     for i, d in enumerate(drives))
    emit(args, data, text)


def add_segment(p):
    p.add_argument('--segment', type=float, default=None,
                   help='IRI segment length, m (default: roughness.segment_length of --params, 100 in ride.yaml)')


def register(sub):
    """Add ``iri`` to the ``tire-ride`` subparsers."""
    p = add_common(sub.add_parser(
        'iri', help='IRI (ASTM E1926) per segment and ISO 8608 class of a road',
        description='The International Roughness Index of the golden car at 80 km/h, per segment and whole, '
                    "and the ISO 8608 class, of a measured profile or of any road of 'tire-ride road'."),
        'ride.yaml')
    road_options(p)
    add_segment(p)
    p.add_argument('--start', type=float, default=None, help='first distance, m (default: the road\'s)')
    p.add_argument('--length', type=float, default=None,
                   help='distance evaluated, m (default: the profile, the events +- 20 m, or road.length)')
    p.add_argument('--dx', type=float, default=None, help=f'sample spacing, m (default {DEFAULT_RESAMPLE_DX:g})')
    p.set_defaults(func=cmd_iri)
