"""``tire-ride response | weighting``: random-road mean squares (sec. 6.3) and ISO 2631-1 weightings."""
from __future__ import annotations

import numpy as np

from ..model.parameters import SPECS, ParameterError
from ..model.road import road_psd_named
from .common import (
    add_common,
    emit,
    float_in_range,
    float_list,
    int_in_range,
    load_params,
    load_values,
    omega_bar_in_range,
    only_for,
)
from .modes import HARMONICS_RANGE

__all__ = ['register', 'response_mean_squares']

#: --f-min / --f-max of the physical convention, Hz: 1 mHz (a 1-km wavelength at 1 m/s) to 1 kHz (the
#: ring's modes reach some hundred Hz; the thesis band is 0.016..159 Hz); the integration is adaptive
BAND_RANGE_HZ = (1e-3, 1e3)
#: --sample-rate of the digital weighting, Hz: the range of model.integration_rate, the rate tire-ride
#: comfort weights a_s at (the filter design is ill-conditioned far above it)
SAMPLE_RATE_RANGE_HZ = (10.0, float(SPECS['model.integration_rate'].maximum))
#: --frequencies of the analog weighting, Hz (ISO 2631-1 defines it up to 400 Hz; |W| ~ 1e-13 at 1 MHz)
MAX_WEIGHTING_FREQUENCY_HZ = 1e6

UNITS = {'T_z': 'N^2', 'T_x': 'N^2', 'Z_u': 'm^2', 'X_u': 'm^2', 'Z_s': 'm^2', 'a_s': 'm^2/s^4',
         'hub': 'm^2', 'F_t': 'N^2'}


def response_mean_squares(p, model: str, convention: str, road, harmonics: int,
                          f_min_hz=None, f_max_hz=None):
    """Mean squares of the hybrid or 2-DOF model at p's speed (see ``tire-ride response``)."""
    from ..model import quarter_car, response
    v = p.speed
    if v <= 0:
        raise ParameterError('--omega-bar', 'the road excitation needs a speed > 0')
    kw = {} if convention == 'thesis' else {'f_min_hz': f_min_hz, 'f_max_hz': f_max_hz}
    if model == '2dof':
        qc = quarter_car.QuarterCarParameters(m_s=p.vehicle.m_s, k=p.vehicle.k, c=p.vehicle.c)
        if convention == 'physical':
            kw['poles'] = quarter_car.damped_poles(qc)
        keys = ['T_z', 'Z_u', 'Z_s', 'a_s', 'F_t']
        ms = response.mean_squares(lambda w: quarter_car.frf(qc, w), v, road=road, convention=convention,
                                   keys=keys, **kw)
        return {k: ms[k] for k in keys}
    from ..model.hybrid import HybridModel
    # mode summation over all modes (sec. 6.2), no truncation: the full model's FRF
    m = HybridModel(p, harmonics, max_frequency=np.inf).modal
    if convention == 'physical':
        kw['poles'] = m.lam[m.lam.imag > 0]
    keys = ['T_z', 'T_x', 'Z_u', 'X_u', 'Z_s', 'a_s', 'hub']
    ms = response.mean_squares(lambda w: m.frf(w, include_unstable=True), v, road=road, convention=convention,
                               keys=keys, **kw)
    return {k: ms[k] for k in keys}


def _band(args) -> tuple[float | None, float | None]:
    """(--f-min, --f-max) in Hz: physical convention only, in BAND_RANGE_HZ, f_min < f_max (the defaults,
    the thesis band 0.1..1000 rad/s, fill in the one not given)."""
    from ..model.response import THESIS_OMEGA_MAX, THESIS_OMEGA_MIN
    given = [(opt, v) for opt, v in (('--f-min', args.f_min), ('--f-max', args.f_max)) if v is not None]
    if not given:
        return None, None
    if args.convention != 'physical':
        raise ParameterError(given[0][0], f'applies to --convention physical only (the {args.convention} '
                             'convention integrates on the fixed grid 0.1:0.1:1000 rad/s)')
    lo, hi = BAND_RANGE_HZ
    f_min = float_in_range(THESIS_OMEGA_MIN / (2 * np.pi) if args.f_min is None else args.f_min, '--f-min',
                           lo, hi, allow_lo=True)
    f_max = float_in_range(THESIS_OMEGA_MAX / (2 * np.pi) if args.f_max is None else args.f_max, '--f-max',
                           lo, hi, allow_lo=True)
    if not f_min < f_max:
        opt = '--f-min' if args.f_min is not None else '--f-max'
        raise ParameterError(opt, f'the band needs --f-min < --f-max; got {f_min:g} .. {f_max:g} Hz')
    return f_min, f_max


def cmd_response(args):
    _, p = load_params(args)
    p = p.with_omega_bar(omega_bar_in_range(p, args.omega_bar, '--omega-bar'))
    n = int_in_range(only_for(args, '--harmonics', args.model == 'hybrid', '--model hybrid', 40,
                              f'--model {args.model}'), '--harmonics', *HARMONICS_RANGE)
    f_min, f_max = _band(args)
    road = road_psd_named(args.road)
    ms = response_mean_squares(p, args.model, args.convention, road, n, f_min, f_max)
    data = {'model': args.model, 'omega_bar': p.omega_bar, 'speed_m_s': p.speed,
            'convention': args.convention, 'road': args.road, 'mean_squares': ms}
    if args.model == 'hybrid':
        data['harmonics'] = n
    notes = []
    if args.model == '2dof':
        notes.append("T_z is the thesis's k_t*Z_u (Z_u absolute); F_t = k_t (Z_u - Z_r) is the tire force")
    if args.model == 'hybrid' and args.convention == 'physical' and p.tire.eta == 0:
        notes.append('tire.eta = 0: undamped ring resonances dominate T_z, T_x, X_u (set tire.eta > 0)')
    if notes:
        data['notes'] = notes
    text = '\n'.join(f'E({k}) = {v:.4e} {UNITS[k]}' for k, v in ms.items()) + \
        ''.join(f'\nnote: {n}' for n in notes)
    emit(args, data, text)


def _weighting_sample_rate(args) -> tuple[float | None, str | None]:
    """(sample rate Hz, where it came from) of ``tire-ride weighting``: None without --digital.

    --digital takes --sample-rate, else model.integration_rate of --params (the rate ``tire-ride comfort``
    weights a_s at).  The analog weighting has no parameters: --sample-rate, --params and --strict
    are refused without --digital, and --params / --strict beside --sample-rate (nothing would be read).
    """
    if not args.digital:
        for opt, given in (('--sample-rate', args.sample_rate is not None), ('--params', args.params is not None),
                           ('--strict', args.strict)):
            if given:
                what = f' ({args.params})' if opt == '--params' else ''
                raise ParameterError(opt, f'applies with --digital only{what}: the analog weighting of ISO 2631-1 '
                                     'has no parameters')
        return None, None
    if args.sample_rate is not None:
        for opt, given in (('--params', args.params is not None), ('--strict', args.strict)):
            if given:
                raise ParameterError(opt, 'not read: --sample-rate is given (--params gives the default '
                                     'sample rate, its model.integration_rate)')
        return float_in_range(args.sample_rate, '--sample-rate', *SAMPLE_RATE_RANGE_HZ, allow_lo=True), \
            '--sample-rate'
    path, values = load_values(args)
    fs = float_in_range(values['model.integration_rate'], 'model.integration_rate', *SAMPLE_RATE_RANGE_HZ,
                        allow_lo=True)
    return fs, f'model.integration_rate of {path}'


def cmd_weighting(args):
    from ..model import comfort
    freqs = np.array(float_list(args.frequencies, '--frequencies'))
    if not np.all(np.isfinite(freqs)) or np.any(freqs < 0) \
            or np.any(freqs > MAX_WEIGHTING_FREQUENCY_HZ):
        raise ParameterError('--frequencies', f'{args.frequencies!r}: need one or more frequencies in the allowed '
                             f'range [0, {MAX_WEIGHTING_FREQUENCY_HZ:g}] Hz')
    try:
        comfort.weighting_definition(args.name)
    except ValueError:
        raise ParameterError('--name', f'{args.name!r} is not a weighting; allowed: '
                             + ', '.join(comfort.WEIGHTINGS)) from None
    fs, source = _weighting_sample_rate(args)
    if fs is not None and np.any(freqs > fs / 2):
        raise ParameterError('--frequencies', f'{freqs.max():g} Hz is above the digital filter\'s range: allowed '
                             f'[0, {fs / 2:g}] Hz (half the sample rate {fs:g} Hz, {source})')
    mag = comfort.weighting_magnitude(args.name, freqs, digital=args.digital, sample_rate=fs)
    data = {'name': args.name, 'frequencies_hz': freqs.tolist(), 'magnitude': np.asarray(mag).tolist(),
            'digital': bool(args.digital)}
    if args.digital:
        data['sample_rate'] = fs
        data['sample_rate_source'] = source
    emit(args, data, '\n'.join(f'{f:10.4g} Hz  |W| = {m:.5f}' for f, m in zip(freqs, mag)))


def register(sub):
    """Add ``response`` and ``weighting`` to the ``tire-ride`` subparsers."""
    p = add_common(sub.add_parser('response', help='random-road mean squares (Table 6.2)'))
    p.add_argument('--model', choices=('hybrid', '2dof'), default='hybrid')
    p.add_argument('--omega-bar', type=float, required=True, help='tire angular velocity, rad/s (v = omega_bar a)')
    p.add_argument('--convention', choices=('thesis', 'physical'), default='physical')
    p.add_argument('--road', default='thesis', help="'thesis' (eq. 6.16) or an ISO 8608 class: C or iso8608:C")
    p.add_argument('--harmonics', type=int, default=None,
                   help=f'Galerkin harmonics of the hybrid model, {HARMONICS_RANGE[0]}..{HARMONICS_RANGE[1]} '
                        '(default 40)')
    p.add_argument('--f-min', type=float, default=None,
                   help=f'physical convention: lower band limit, Hz, {BAND_RANGE_HZ[0]:g}..{BAND_RANGE_HZ[1]:g} '
                        '(default 0.1 rad/s)')
    p.add_argument('--f-max', type=float, default=None,
                   help=f'physical convention: upper band limit, Hz, {BAND_RANGE_HZ[0]:g}..{BAND_RANGE_HZ[1]:g} '
                        '(default 1000 rad/s)')
    p.set_defaults(func=cmd_response)

    p = add_common(sub.add_parser('weighting', help='ISO 2631-1 weighting magnitude'))
    p.add_argument('--name', required=True, help='Wk or Wd')
    p.add_argument('--frequencies', required=True, help='comma-separated frequencies, Hz')
    p.add_argument('--digital', action='store_true', help='the digital filter instead of the analog weighting')
    p.add_argument('--sample-rate', type=float, default=None,
                   help=f'Hz, with --digital, {SAMPLE_RATE_RANGE_HZ[0]:g}..{SAMPLE_RATE_RANGE_HZ[1]:g} '
                        '(default: model.integration_rate of --params)')
    p.set_defaults(func=cmd_weighting)
