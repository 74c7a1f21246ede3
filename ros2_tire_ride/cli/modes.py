"""``tire-ride ring | modes | compare | shapes``: frequencies and mode shapes (ch. 2, 4, 5)."""
from __future__ import annotations

import numpy as np

from ..model.modes import AXIAL_JUMPS, METHODS, compare_frequencies, mode_shapes, natural_frequencies
from ..model.parameters import SPECS, ParameterError
from .common import add_common, emit, int_in_range, load_params, omega_bar_in_range, only_for

__all__ = ['register', 'shapes_json', 'shapes_text']

#: the nodes' limit on the Galerkin harmonics (model.harmonics); 60 is Table 6.1's
HARMONICS_RANGE = (int(SPECS['model.harmonics'].minimum), int(SPECS['model.harmonics'].maximum))
#: finite elements N of the FE ring: 12 resolve the first modes poorly, 4000 take minutes
ELEMENTS_RANGE = (12, 4000)
#: modes listed as text by ``tire-ride modes`` (--json lists every one)
TEXT_MODES = 11


def _model_error(name: str):
    """A ``ValueError`` of the model layer as a ParameterError naming the option ``name``."""
    def wrap(fn, *a, **kw):
        try:
            return fn(*a, **kw)
        except ParameterError:
            raise
        except ValueError as exc:
            raise ParameterError(name, str(exc)) from None
    return wrap


# ------------------------------------------------------------------ ring
def cmd_ring(args):
    from ..model.ring import ring_frequencies
    _, p = load_params(args)
    ob = omega_bar_in_range(p, args.omega_bar, '--omega-bar')
    n = int_in_range(args.n, '--n', 0, 10000)
    modes = ring_frequencies(p.tire, ob, n, frame=args.frame)
    waves = [{'frequency_rad_s': float(abs(r.real)), 'root_rad_s': float(r.real), 'direction':
              {1: 'positive-going', -1: 'negative-going', 0: 'standing'}[int(d)]}
             for r, d in zip(modes.roots, modes.directions) if abs(r.imag) < 1e-9 and abs(r.real) > 1e-9]
    data = {'n': n, 'omega_bar': ob, 'frame': args.frame,
            'frequencies_rad_s': modes.frequencies_rad_s.tolist(), 'waves': waves}
    emit(args, data, f'n = {n}, omega_bar = {ob:g} rad/s ({args.frame}): '
         + ', '.join(f'{w:.2f}' for w in modes.frequencies_rad_s) + ' rad/s')


# ------------------------------------------------------------------ modes
def method_arguments(p) -> None:
    """``--harmonics``, ``--elements`` and ``--axial-jump``, each for its own ``--method`` (read back with
    :func:`method_options`)."""
    p.add_argument('--harmonics', type=int, default=None, help='--method galerkin: harmonics n (default 40)')
    p.add_argument('--elements', type=int, default=None, help='--method fem: finite elements N (default 144)')
    p.add_argument('--axial-jump', choices=AXIAL_JUMPS, default=None,
                   help='--method exact: form of the cut condition (5.6) (default printed)')


def method_options(args, method: str, harmonics_default: int = 40, elements_default: int = 144,
                   harmonics_range=HARMONICS_RANGE) -> tuple:
    """(harmonics, elements, axial jump) for ``method``: each option applies to its own method
    (``--harmonics`` galerkin, ``--elements`` fem, ``--axial-jump`` exact, where the parser has it) and is
    refused for another, not ignored."""
    here = f'--method {method}'
    n = int_in_range(only_for(args, '--harmonics', method == 'galerkin', '--method galerkin', harmonics_default,
                              here), '--harmonics', *harmonics_range)
    ne = int_in_range(only_for(args, '--elements', method == 'fem', '--method fem', elements_default, here),
                      '--elements', *ELEMENTS_RANGE)
    jump = only_for(args, '--axial-jump', method == 'exact', '--method exact', 'printed', here) \
        if hasattr(args, 'axial_jump') else 'printed'
    return n, ne, jump


def cmd_modes(args):
    from ..model import galerkin
    _, p = load_params(args)
    p = p.with_omega_bar(omega_bar_in_range(p, args.omega_bar, '--omega-bar'))
    if not args.shapes:                          # refused, not ignored
        for opt, v in (('--shape-modes', args.shape_modes), ('--points', args.points)):
            if v is not None:
                raise ParameterError(opt, 'applies with --shapes only')
    if args.static_relation != 'consistent' and args.method != 'fem':
        raise ParameterError('--static-relation', 'applies to --method fem only')
    n, ne, _ = method_options(args, args.method, 5, 72)
    if args.damped:
        if args.shapes:
            raise ParameterError('--shapes', 'mode shapes are those of the undamped model; drop --damped')
        if args.method != 'galerkin':
            raise ParameterError('--damped', 'damped eigenvalues are computed with --method galerkin')
        lam = galerkin.damped_eigenvalues(p, n)
        scale = np.abs(lam).max()
        lam = lam[lam.imag > 1e-9 * scale]
        lam = lam[np.argsort(lam.imag)]
        data = {'method': 'galerkin', 'harmonics': n, 'omega_bar': p.omega_bar,
                'frequencies_rad_s': lam.imag.tolist(),
                'eigenvalues': [[float(x.real), float(x.imag)] for x in lam]}
        text = '\n'.join(f'{i + 1:3d}  {x.real:+.6g} {x.imag:+.6f}j' for i, x in enumerate(lam))
        emit(args, data, text)
        return
    # natural frequencies are those of the undamped model (chapters 4-5)
    w = natural_frequencies(p, args.method, harmonics=n, elements=ne, static_relation=args.static_relation)
    data = {'method': args.method, 'omega_bar': p.omega_bar, 'frequencies_rad_s': w.tolist(),
            'eigenvalues': [[0.0, float(x)] for x in w]}
    what = {'galerkin': f'Galerkin n = {n}', 'exact': 'exact solution',
            'fem': f'FEM N = {ne} ({args.static_relation} T1)'}[args.method]
    if args.method == 'galerkin':
        data['harmonics'] = n
    if args.method == 'fem':
        data['elements'] = ne
        data['static_relation'] = args.static_relation
    shown = w if args.method != 'fem' else w[:TEXT_MODES]
    head = (f'{what}, omega_bar = {p.omega_bar:g} rad/s: {w.size} undamped natural frequencies'
            + (f' (the first {shown.size} shown; --json lists all)' if shown.size < w.size else ''))
    text = '\n'.join([head] + [f'{i + 1:3d}  {x:.6f} rad/s' for i, x in enumerate(shown)])
    if args.shapes:
        k = int_in_range(4 if args.shape_modes is None else args.shape_modes, '--shape-modes', 1, min(30, w.size))
        pts = int_in_range(361 if args.points is None else args.points, '--points', 3, 100001)
        shapes = _model_error('--shape-modes')(mode_shapes, p, args.method, k, n, ne, pts,
                                               static_relation=args.static_relation)
        data['shapes'] = shapes_json(shapes)
        text += '\nmode shapes (max |U| = 1; --json for U(phi), V(phi)):\n'
        text += '\n'.join(shapes_text(shapes))
    emit(args, data, text)


# ------------------------------------------------------------------ compare, shapes
def cmd_compare(args):
    _, p = load_params(args)
    ob = omega_bar_in_range(p, args.omega_bar, '--omega-bar')
    int_in_range(args.harmonics, '--harmonics', 1, 200)
    int_in_range(args.elements, '--elements', *ELEMENTS_RANGE)
    int_in_range(args.modes, '--modes', 1, 30)
    data = _model_error('--modes')(compare_frequencies, p.with_omega_bar(ob), args.modes, args.harmonics,
                                   args.elements, args.axial_jump)
    rows = [f'omega_bar = {ob:g} rad/s; Galerkin n = {args.harmonics}, FEM N = {args.elements}, '
            f'exact ({args.axial_jump} axial jump)',
            f'{"mode":>4} {"exact":>11} {"galerkin":>11} {"rel.err":>10} {"fem":>11} {"rel.err":>10}  rad/s']
    for m in data['modes']:
        rows.append(f'{m["mode"]:4d} {m["exact"]:11.4f} {m["galerkin"]:11.4f} {m["rel_error_galerkin"]:+10.2e} '
                    f'{m["fem"]:11.4f} {m["rel_error_fem"]:+10.2e}')
    emit(args, data, '\n'.join(rows))


def shapes_json(shapes) -> dict:
    """JSON of mode shapes (``tire-ride shapes``, ``tire-ride modes --shapes``): a common phi grid
    (rad, phi = pi at the road) and per mode omega, U, V (as [re, im]), Z_u, X_u, Z_s."""
    modes = [{'mode': i + 1, 'omega_rad_s': s.omega, 'U': np.asarray(s.U, complex),
              'V': np.asarray(s.V, complex), 'Z_u': complex(s.Z_u), 'X_u': complex(s.X_u),
              'Z_s': complex(s.Z_s)} for i, s in enumerate(shapes)]
    return {'normalization': 'max |U| = 1, U = +1 there', 'time_dependence': 'exp(+j omega t)',
            'phi': shapes[0].phi, 'modes': modes}


def shapes_text(shapes) -> list[str]:
    """One line per mode: omega and the hub and body amplitudes (Z_u, X_u, Z_s, Z_s/Z_u)."""
    from ..figures.modes import complex_text as c
    text = []
    for i, s in enumerate(shapes):
        ratio = c(s.Z_s / s.Z_u) if abs(s.Z_u) > 1e-9 else 'n/a (Z_u = 0)'
        text.append(f'{i + 1:3d} omega = {s.omega:10.4f} rad/s  Z_u = {c(s.Z_u)}  X_u = {c(s.X_u)}  '
                    f'Z_s = {c(s.Z_s)}  Z_s/Z_u = {ratio}')
    return text


def cmd_shapes(args):
    _, p = load_params(args)
    ob = omega_bar_in_range(p, args.omega_bar, '--omega-bar')
    n, ne, jump = method_options(args, args.method, harmonics_range=(1, 200))
    k = int_in_range(args.modes, '--modes', 1, 30)
    pts = int_in_range(args.points, '--points', 3, 100001)
    shapes = _model_error('--modes')(mode_shapes, p.with_omega_bar(ob), args.method, k, n, ne, pts, jump)
    data = {'method': args.method, 'omega_bar': ob, **shapes_json(shapes)}
    if args.method == 'galerkin':
        data['harmonics'] = n
    if args.method == 'fem':
        data['elements'] = ne
    if args.method == 'exact':
        data['axial_jump'] = jump
    text = [f'{args.method} mode shapes, omega_bar = {ob:g} rad/s (max |U| = 1); '
            'use --json for U(phi), V(phi)'] + shapes_text(shapes)
    emit(args, data, '\n'.join(text))


# ------------------------------------------------------------------ parsers
def register(sub):
    """Add ``ring``, ``modes``, ``compare`` and ``shapes`` to the ``tire-ride`` subparsers."""
    p = add_common(sub.add_parser('ring', help='center-fixed ring frequencies (Tables 2.1-2.3)'))
    p.add_argument('--omega-bar', type=float, default=0.0, help='ring angular velocity, rad/s')
    p.add_argument('--frame', choices=('rotating', 'non-rotating'), default='rotating')
    p.add_argument('--n', type=int, required=True, help='circumferential harmonic n >= 0')
    p.set_defaults(func=cmd_ring)

    p = add_common(sub.add_parser('modes', help='hybrid-model natural frequencies / damped eigenvalues'))
    p.add_argument('--method', choices=('galerkin', 'exact', 'fem'), default='galerkin')
    p.add_argument('--harmonics', type=int, default=None,
                   help=f'--method galerkin: harmonics n (N_hat = 2n + 1), {HARMONICS_RANGE[0]}..'
                        f'{HARMONICS_RANGE[1]} (default 5)')
    p.add_argument('--elements', type=int, default=None,
                   help=f'--method fem: finite elements N, {ELEMENTS_RANGE[0]}..{ELEMENTS_RANGE[1]} (default 72)')
    p.add_argument('--static-relation', choices=('consistent', 'printed'), default='consistent',
                   help="FE element's u-v relation T1: N0 = 0 (consistent) or eq. 4.37 as printed")
    p.add_argument('--omega-bar', type=float, default=0.0, help='tire angular velocity, rad/s')
    p.add_argument('--damped', action='store_true', help='damped eigenvalues (Table 6.1)')
    p.add_argument('--shapes', action='store_true',
                   help='add mode shapes: U, V on a phi grid, Z_u, X_u, Z_s (as tire-ride shapes)')
    p.add_argument('--shape-modes', type=int, default=None, help='with --shapes: the first K modes (default 4)')
    p.add_argument('--points', type=int, default=None,
                   help='with --shapes: phi grid points on [-pi, pi] (FEM: at least this many; default 361)')
    p.set_defaults(func=cmd_modes)

    p = add_common(sub.add_parser('compare', help='exact vs Galerkin vs FEM natural frequencies (Fig. 5.3)'))
    p.add_argument('--omega-bar', type=float, default=0.0, help='tire angular velocity, rad/s')
    p.add_argument('--harmonics', type=int, default=40, help='Galerkin harmonics n (default 40)')
    p.add_argument('--elements', type=int, default=144, help='finite elements N (default 144)')
    p.add_argument('--modes', type=int, default=11, help='number of modes (default 11)')
    p.add_argument('--axial-jump', choices=AXIAL_JUMPS, default='printed',
                   help='exact solution: cut condition (5.6) as printed or with the momentum flux')
    p.set_defaults(func=cmd_compare)

    p = add_common(sub.add_parser('shapes', help='mode shapes U(phi), V(phi), Z_u, X_u, Z_s (Figs. 5.4-5.13)'))
    p.add_argument('--method', choices=METHODS, default='exact')
    p.add_argument('--omega-bar', type=float, default=0.0, help='tire angular velocity, rad/s')
    method_arguments(p)
    p.add_argument('--modes', type=int, default=4, help='number of modes k (default 4)')
    p.add_argument('--points', type=int, default=361,
                   help='phi grid points on [-pi, pi] (FEM: at least this many, on its elements)')
    p.set_defaults(func=cmd_shapes)
