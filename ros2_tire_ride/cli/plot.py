"""``tire-ride plot NAME``: the thesis figures (:mod:`ros2_tire_ride.figures`) as images or JSON."""
from __future__ import annotations

import math

from ..figures import FIGURES
from ..figures.core import FigureData, render
from ..model.modes import AXIAL_JUMPS, METHODS
from ..model.parameters import ParameterError, validate_value
from .common import (
    add_common,
    check_image_out,
    config_dir,
    float_in_range,
    float_list,
    int_in_range,
    load_params,
    omega_bar_in_range,
    path_arg,
    print_json,
)
from .modes import ELEMENTS_RANGE, method_arguments, method_options

__all__ = ['register']


def _check_harmonics_elements(args):
    int_in_range(args.harmonics, '--harmonics', 1, 200)
    int_in_range(args.elements, '--elements', *ELEMENTS_RANGE)


def _eta(args) -> float:
    """``--eta`` (s), default ``tire.eta`` of ``--params`` if given (it was ignored for ride.yaml's, while the
    rest came from the file), else of config/ride.yaml (the damped tire of the node suite)."""
    from ..model.parameters import read_parameter_file
    if args.eta is None:
        return float(read_parameter_file(args.params or config_dir() / 'ride.yaml').values['tire.eta'])
    try:
        return float(validate_value('tire.eta', args.eta))
    except ParameterError as exc:
        raise exc.renamed('--eta') from None


def _roughness_figure(args) -> FigureData:
    from ..figures.roughness import roughness_figure
    from ..model.roughness import profile_roughness
    from .roughness import road_samples
    x, z, desc = road_samples(args)
    seg = float_in_range(args.segment, '--segment', 0.0, 1e5)
    try:
        res = profile_roughness(x, z, seg)
    except ValueError as exc:
        raise ParameterError('--length', str(exc)) from None
    return roughness_figure(x, z, res, f"road {desc.get('kind')}")


def _estimate_figure(args) -> FigureData:
    from ..bag.cli import estimate_from_args
    from ..figures.estimate import estimate_figure
    seconds = float_in_range(args.seconds, '--seconds', 0.1, 1e6, allow_lo=True)
    return estimate_figure(estimate_from_args(args), seconds)


def _figure_from_args(args) -> FigureData:
    from ..figures import modes, spectra
    name = args.figure
    if name == 'roughness':                      # a road, not the tire: no HybridParameters needed
        return _roughness_figure(args)
    if name == 'estimate':                       # a bag's sensors through the observer
        return _estimate_figure(args)
    _, p = load_params(args)
    if name == 'ring-bifurcation':
        ob = float_list(args.omega_bars, '--omega-bars') if args.omega_bars is not None else None
        if ob is not None:
            ob = [omega_bar_in_range(p, w, '--omega-bars') for w in ob]
        nmax = int_in_range(args.max_n, '--max-n', 0, 40)
        split = float_in_range(args.split, '--split', 0.0, 1e6, allow_lo=True)     # rad/s
        return modes.ring_bifurcation_data(p.tire, ob, range(nmax + 1), split)
    if name == 'galerkin-convergence':
        ob = omega_bar_in_range(p, args.omega_bar, '--omega-bar')
        nmax = int_in_range(args.max_harmonics, '--max-harmonics', 1, 100)
        k = int_in_range(args.modes, '--modes', 1, 30)
        return modes.galerkin_convergence_data(p.with_omega_bar(ob), range(1, nmax + 1), k, args.reference,
                                               args.axial_jump)
    if name in ('campbell', 'method-comparison'):
        if name == 'campbell':            # (the comparison draws all three methods: each option applies)
            n, ne, jump = method_options(args, args.method, harmonics_range=(1, 200))
        else:
            _check_harmonics_elements(args)
            n, ne, jump = args.harmonics, args.elements, args.axial_jump
        ob = [omega_bar_in_range(p, w, '--omega-bars') for w in float_list(args.omega_bars, '--omega-bars')]
        k = int_in_range(args.modes, '--modes', 1, 30)
        try:
            if name == 'campbell':
                return modes.campbell_data(p, args.method, ob, k, n, ne, jump)
            return modes.method_comparison_data(p, ob, k, n, ne, jump)
        except ValueError as exc:
            raise ParameterError('--modes', str(exc)) from None
    if name == 'mode-shapes':
        n, ne, jump = method_options(args, args.method, harmonics_range=(1, 200))
        ob = omega_bar_in_range(p, args.omega_bar, '--omega-bar')
        k = int_in_range(args.modes, '--modes', 1, 12)
        try:
            return modes.mode_shapes_data(p.with_omega_bar(ob), args.method, k, n, ne, jump)
        except ValueError as exc:
            raise ParameterError('--modes', str(exc)) from None
    if name == 'response-psd':
        int_in_range(args.harmonics, '--harmonics', 1, 200)
        ob = float_list(args.omega_bars, '--omega-bars')
        for w in ob:
            if omega_bar_in_range(p, w, '--omega-bars') <= 0:
                raise ParameterError('--omega-bars', 'the road excitation needs omega_bar > 0 '
                                     '(speed v = omega_bar a)')
        from ..model.road import road_model_name
        road_model_name(args.road, '--road', allow_none=False)
        return spectra.response_psd_data(p, args.signal, ob, args.units, args.convention, args.harmonics,
                                         _eta(args), args.road, int_in_range(args.points, '--points', 50, 200000))
    if name == 'comfort-spectra':
        speeds = float_list(args.speeds, '--speeds')
        for v in speeds:
            if not (math.isfinite(v) and v > 0):
                raise ParameterError('--speeds', f'{v!r} must be a speed > 0 m/s')
            try:                       # the speed parameter's range (101 and 639 m/s were drawn)
                validate_value('speed', v)
            except ParameterError as exc:
                raise exc.renamed('--speeds', ' (as speed)') from None
        from ..model.road import road_model_name
        road_model_name(args.road, '--road', allow_none=False)
        return spectra.comfort_spectra_data(p, speeds, _eta(args), args.road)
    raise ParameterError('NAME', f'{name!r} is not a figure; allowed: {", ".join(FIGURES)}')


def cmd_plot(args):
    out = check_image_out(args.out)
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
        print_json(fig.to_json())
    else:
        print(f'wrote {out}' + ''.join(f'\nnote: {n}' for n in fig.notes))


def register(sub):
    """Add ``plot NAME`` to the ``tire-ride`` subparsers."""
    from ..figures.spectra import PSD_SIGNALS
    plot = sub.add_parser('plot', help='thesis figures as PNG (' + ', '.join(FIGURES) + ')')
    figs = plot.add_subparsers(dest='figure', required=True, metavar='NAME')

    def fig_parser(name, help_text, params='thesis.yaml'):
        q = add_common(figs.add_parser(name, help=help_text, description=help_text), params)
        q.add_argument('--out', type=path_arg, default=None,
                       help='image file to write (.png, .svg, .pdf), in an existing directory')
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
    method_arguments(q)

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
    method_arguments(q)

    q = fig_parser('response-psd', 'response PSDs for several speeds, hybrid beside 2-DOF (Figs. 6.2-6.12)')
    q.add_argument('--signal', choices=PSD_SIGNALS, default='T_z')
    q.add_argument('--units', choices=('rad/s', 'Hz'), default='rad/s')
    q.add_argument('--omega-bars', default='20,40,60,80,100', help='comma-separated omega_bar values, rad/s')
    q.add_argument('--convention', choices=('physical', 'thesis'), default='physical',
                   help='one-sided G_r (physical) or the two-sided S_r of eq. (6.16) (thesis)')
    q.add_argument('--eta', type=float, default=None,
                   help='tire damping tire.eta, s (default: that of --params, else of config/ride.yaml; '
                   '0 = the thesis tire)')
    q.add_argument('--harmonics', type=int, default=20,
                   help='Galerkin harmonics of the hybrid FRF (default 20; tire-ride response uses 40)')
    q.add_argument('--road', default='thesis', help="'thesis' (eq. 6.16) or an ISO 8608 class: C or iso8608:C")
    q.add_argument('--points', type=int, default=1500, help='log-spaced base grid points (plus pole points)')

    q = fig_parser('roughness', 'IRI per segment along the road beside the profile, PSD with the ISO 8608 classes',
                   'ride.yaml')
    from .comfort import road_options
    from .roughness import add_segment
    road_options(q)
    add_segment(q)
    q.add_argument('--start', type=float, default=None, help="first distance, m (default: the road's)")
    q.add_argument('--length', type=float, default=None,
                   help='distance evaluated, m (default: the profile, the events +- 20 m, or road.length)')
    q.add_argument('--dx', type=float, default=None, help='sample spacing, m (default 0.025)')

    q = fig_parser('estimate', "a bag's T_z_lp and road: the observer's estimate with its 2-sigma band beside the "
                   'truth (tire-ride bag estimate)', 'ride.yaml')
    from ..bag.cli import add_estimate_options
    add_estimate_options(q)
    q.add_argument('--seconds', type=float, default=4.0, help='the last this many seconds (default 4)')

    q = fig_parser('comfort-spectra', 'body acceleration PSD, unweighted and ISO 2631-1 Wk-weighted')
    q.add_argument('--speeds', default='12.8,19.2,32', help='comma-separated speeds, m/s')
    q.add_argument('--eta', type=float, default=None,
                   help='tire damping, s (default: that of --params, else of config/ride.yaml)')
    q.add_argument('--road', default='thesis', help="'thesis' (eq. 6.16) or an ISO 8608 class: C or iso8608:C")
