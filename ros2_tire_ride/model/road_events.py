"""Discrete road events and measured road profiles, superposable on a synthesized road (issue 6).

Everything here is a *road* in the sense of :class:`~ros2_tire_ride.model.road.RoadProfile`:
an object with ``evaluate(x) -> (Z_r(x) in m, dZ_r/dx in m/m)`` for distances
``x`` (m, any array shape): :class:`RoadEvent` (bump, pothole, cleat, step:
C1 half-cosine shapes, grammar ``kind@position:height:length[:ramp]`` of
:func:`parse_events`), :class:`MeasuredProfile` (a CSV profile, spline or
PCHIP, ``stop`` or ``loop`` at its end; :func:`load_profile_csv`) and
:class:`RoadWithEvents` (a base road plus events).  :func:`road_from_values`
builds the road of the ``road.*`` parameters, as the road publisher samples
it; :func:`plausibility_warnings` flags elevations and slopes no road has.

The shapes, the resolution rule, the CSV format and the interpolation
choices: ``docs/road_events.md`` and ``docs/road_profile_csv.md``.
"""
from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .parameters import ParameterError, check_road_band

__all__ = [
    'EVENT_KINDS', 'RoadEvent', 'parse_events', 'format_events', 'RoadWithEvents',
    'MeasuredProfile', 'parse_profile_csv', 'load_profile_csv', 'PROFILE_CSV_HEADER',
    'PROFILE_MODES', 'INTERPOLATIONS', 'road_from_values', 'resolution_warnings',
    'MAX_EVENT_HEIGHT_M', 'MAX_EVENT_LENGTH_M', 'MIN_EVENT_LENGTH_M', 'MIN_EVENT_RAMP_M', 'MAX_EVENT_POSITION_M',
]

EVENT_KINDS = ('bump', 'pothole', 'cleat', 'step')
PROFILE_CSV_HEADER = ('distance_m', 'elevation_m')
PROFILE_MODES = ('stop', 'loop')
INTERPOLATIONS = ('spline', 'pchip')
#: Sanity limits of the spec parser (the model is linear; these only catch unit slips).
MAX_EVENT_HEIGHT_M = 1.0
MAX_EVENT_LENGTH_M = 1000.0
#: shorter than these no road feature is (a tire's contact patch is ~0.1 m long); they would only ask
#: for a sampling finer than any command takes
MIN_EVENT_LENGTH_M = 1e-3
MIN_EVENT_RAMP_M = 1e-4
#: positions beyond a million km are a unit slip (and lose the float resolution of the shapes: the spacing of
#: doubles is 0.1 um at 1e9 m, 1e284 m at 1e300 m)
MAX_EVENT_POSITION_M = 1e9
#: |elevation| of a measured profile (m): above any road on earth, far below what overflows a mean square
MAX_PROFILE_ELEVATION_M = 1e4
#: closest samples of a measured profile (m): finer than any profiler's spacing (texture lasers: 0.5 mm)
MIN_PROFILE_SPACING_M = 1e-4
_PI = math.pi


# ---------------------------------------------------------------------------
# Discrete events
# ---------------------------------------------------------------------------

def _ramp(s):
    """Half-cosine ramp R(s) = (1 - cos pi s)/2 and its first two derivatives, s in [0, 1]."""
    c, sn = np.cos(_PI * s), np.sin(_PI * s)
    return 0.5 * (1.0 - c), 0.5 * _PI * sn, 0.5 * _PI * _PI * c


class _ByDerivative:
    """``elevation``, ``slope``, ``curvature`` and ``evaluate`` from one ``derivative(x, order)``."""

    def elevation(self, x_m):
        """Elevation Z (m) at distances x (m)."""
        return self.derivative(x_m, 0)

    def slope(self, x_m):
        """Slope dZ/dx (m/m) at distances x (m)."""
        return self.derivative(x_m, 1)

    def curvature(self, x_m):
        """d^2Z/dx^2 (1/m) at distances x (m)."""
        return self.derivative(x_m, 2)

    def evaluate(self, x_m):
        """(elevation m, slope m/m) at distances x (m), like ``RoadProfile.evaluate``."""
        return self.derivative(x_m, 0), self.derivative(x_m, 1)


@dataclass(frozen=True)
class RoadEvent(_ByDerivative):
    """One discrete road event (docs/road_events.md for the shapes).

    ``kind`` one of :data:`EVENT_KINDS`; ``position_m`` leading edge x0 (m);
    ``height_m`` signed height h (m); ``length_m`` L (m, for a step the ramp
    length); ``ramp_m`` the edge ramp r of a pothole / cleat (m, default L/4;
    ignored otherwise).  Invalid values raise ``ParameterError``.
    """

    kind: str
    position_m: float
    height_m: float
    length_m: float
    ramp_m: float | None = None
    name: str = field(default='event', compare=False)

    def __post_init__(self):
        n = self.name
        if self.kind not in EVENT_KINDS:
            raise ParameterError(n, f'unknown kind {self.kind!r}; allowed: {", ".join(EVENT_KINDS)}')
        for attr, label in (('position_m', 'position'), ('height_m', 'height'), ('length_m', 'length')):
            v = getattr(self, attr)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ParameterError(n, f'{label} {v!r} is not a finite number (m)')
            object.__setattr__(self, attr, float(v))
        h, L = self.height_m, self.length_m
        if abs(self.position_m) > MAX_EVENT_POSITION_M:
            raise ParameterError(n, f'position {self.position_m:g} m is not allowed; allowed: '
                                 f'[-{MAX_EVENT_POSITION_M:g}, {MAX_EVENT_POSITION_M:g}] m')
        if h == 0.0 or abs(h) > MAX_EVENT_HEIGHT_M:
            raise ParameterError(n, f'height {h:g} m is not allowed; allowed: 0 < |height| <= '
                                 f'{MAX_EVENT_HEIGHT_M:g} m (signed)')
        if not (MIN_EVENT_LENGTH_M <= L <= MAX_EVENT_LENGTH_M):
            raise ParameterError(n, f'length {L:g} m is not allowed; allowed: [{MIN_EVENT_LENGTH_M:g}, '
                                 f'{MAX_EVENT_LENGTH_M:g}] m')
        if self.kind == 'pothole' and h > 0:
            raise ParameterError(n, f'a pothole is a dip: height {h:g} m must be negative '
                                 '(use cleat for a raised plateau)')
        if self.kind in ('pothole', 'cleat'):
            r = 0.25 * L if self.ramp_m is None else self.ramp_m
            if isinstance(r, bool) or not isinstance(r, (int, float)) or not math.isfinite(r) \
                    or not (MIN_EVENT_RAMP_M <= r <= 0.5 * L):
                raise ParameterError(n, f'ramp {r!r} m is not allowed; allowed: [{MIN_EVENT_RAMP_M:g}, '
                                     f'length/2 = {0.5 * L:g}] m')
            object.__setattr__(self, 'ramp_m', float(r))
        elif self.ramp_m is not None:
            raise ParameterError(n, f'a {self.kind} takes no ramp field (its shape is fixed by its length)')

    # ---- geometry
    @property
    def end_m(self) -> float:
        """Trailing edge x0 + L, m."""
        return self.position_m + self.length_m

    @property
    def rise_m(self) -> float:
        """Elevation change left behind the event (h for a step, 0 otherwise), m."""
        return self.height_m if self.kind == 'step' else 0.0

    def _ramps(self):
        """(up ramp length, down ramp length or 0) of the generic shape."""
        if self.kind == 'step':
            return self.length_m, 0.0
        if self.kind == 'bump':
            return 0.5 * self.length_m, 0.5 * self.length_m
        return self.ramp_m, self.ramp_m

    @property
    def max_slope(self) -> float:
        """Peak |dZ/dx| (m/m): pi |h| / (2 r) for the steepest ramp r (pi |h| / L for a bump)."""
        return _PI * abs(self.height_m) / (2.0 * self._ramps()[0])

    @property
    def shortest_feature_m(self) -> float:
        """Shortest ramp or flat part, m (what the sampling must resolve)."""
        up, down = self._ramps()
        flat = self.length_m - up - down
        parts = [up] + ([down] if down > 0 else []) + ([flat] if flat > 1e-12 * self.length_m else [])
        return min(parts)

    # ---- evaluation
    def _local(self, s: np.ndarray, order: int):
        """Derivative ``order`` (0, 1, 2) of the shape at local s = x - x0 with 0 < s < L."""
        h, L = self.height_m, self.length_m
        up, down = self._ramps()
        out = np.full(s.shape, h if order == 0 else 0.0)
        m = s < up
        if m.any():
            r = _ramp(s[m] / up)[order]
            out[m] = h * r / up ** order
        if down > 0:
            m = s > L - down
            if m.any():
                r = _ramp((L - s[m]) / down)[order]
                out[m] = h * r * (-1.0 / down) ** order
        return out

    def derivative(self, x_m, order: int = 0):
        """d^order Z / dx^order (order 0: m, 1: m/m, 2: 1/m) at distances ``x_m`` (any shape)."""
        x = np.asarray(x_m, dtype=float)
        s = x - self.position_m
        out = np.zeros(x.shape)
        if order == 0:
            out[s >= self.length_m] = self.rise_m
        inside = (s > 0.0) & (s < self.length_m)
        if inside.any():
            out[inside] = self._local(s[inside], order)
        return out if out.ndim else float(out)

    def spec(self) -> str:
        """The compact spec item that parses back to this event."""
        s = f'{self.kind}@{self.position_m!r}:{self.height_m!r}:{self.length_m!r}'
        if self.kind in ('pothole', 'cleat') and self.ramp_m != 0.25 * self.length_m:
            s += f':{self.ramp_m!r}'
        return s

    def describe(self) -> dict:
        """JSON-ready summary."""
        d = {'kind': self.kind, 'position_m': self.position_m, 'height_m': self.height_m,
             'length_m': self.length_m, 'end_m': self.end_m, 'max_slope': self.max_slope,
             'shortest_feature_m': self.shortest_feature_m}
        if self.kind in ('pothole', 'cleat'):
            d['ramp_m'] = self.ramp_m
        return d


def _finite(name: str, what: str, text: str, unit: str = '') -> float:
    """``text`` as a finite float, or ParameterError(name) saying that ``what`` is not a (finite) number."""
    try:
        v = float(text)
    except ValueError:
        raise ParameterError(name, f'{what} {text!r} is not a number{unit}') from None
    if not math.isfinite(v):
        raise ParameterError(name, f'{what} {text!r} is not finite')
    return v


def parse_events(spec: str | None, name: str = 'road.events') -> list[RoadEvent]:
    """Parse ``kind@position:height:length[:ramp],...`` (SI units) into :class:`RoadEvent` s.

    ``None``, ``''`` and ``'none'`` give ``[]``.  Raises ``ParameterError``
    (named ``name``) that quotes the bad item, e.g. ``road.events: item 2
    'pothol@120:-0.04:0.8': unknown kind 'pothol'; allowed: ...``.
    """
    if spec is None:
        return []
    if not isinstance(spec, str):
        raise ParameterError(name, f'{spec!r} is not a string of kind@position:height:length items')
    text = spec.strip()
    if text == '' or text.lower() == 'none':
        return []
    events = []
    for i, raw in enumerate(text.split(','), start=1):
        item = raw.strip()
        where = f'{name}: item {i} {item!r}'
        if not item:
            raise ParameterError(name, f'item {i} is empty (stray comma in {spec!r})')
        if item.count('@') != 1:
            raise ParameterError(name, f'item {i} {item!r}: expected kind@position:height:length[:ramp]')
        kind, rest = (p.strip() for p in item.split('@'))
        kind = kind.lower()
        if kind not in EVENT_KINDS:
            raise ParameterError(name, f'item {i} {item!r}: unknown kind {kind!r}; allowed: '
                                 f'{", ".join(EVENT_KINDS)}')
        fields = [f.strip() for f in rest.split(':')]
        labels = ['position', 'height', 'length', 'ramp']
        n_max = 4 if kind in ('pothole', 'cleat') else 3
        if not (3 <= len(fields) <= n_max):
            want = 'position:height:length[:ramp]' if n_max == 4 else 'position:height:length'
            raise ParameterError(name, f'item {i} {item!r}: a {kind} needs {want} '
                                 f'({len(fields)} field(s) given)')
        values = [_finite(name, f'item {i} {item!r}: {lab}', f, ' (m)') for lab, f in zip(labels, fields)]
        try:
            events.append(RoadEvent(kind, values[0], values[1], values[2],
                                    values[3] if len(values) == 4 else None, name=where))
        except ParameterError as exc:
            raise ParameterError(name, str(exc)[len(name) + 2:]) from None
    return events


def format_events(events: Sequence[RoadEvent]) -> str:
    """Inverse of :func:`parse_events` (round trip exact)."""
    return ','.join(e.spec() for e in events)


def resolution_warnings(events: Sequence[RoadEvent], speed_m_s: float, sample_rate_hz: float,
                        min_samples: float = 4.0) -> list[str]:
    """Messages for events whose shortest feature spans fewer than ``min_samples`` samples
    at ``speed_m_s`` and ``sample_rate_hz`` (docs/road_events.md, "Resolution")."""
    out = []
    if not (speed_m_s > 0 and sample_rate_hz > 0):
        return out
    step = speed_m_s / sample_rate_hz
    for e in events:
        n = e.shortest_feature_m / step
        if n < min_samples:
            out.append(f'{e.spec()}: shortest feature {e.shortest_feature_m:g} m spans {n:.2g} samples '
                       f'at {speed_m_s:g} m/s and {sample_rate_hz:g} Hz (< {min_samples:g}); '
                       'lengthen it or raise the sample rate')
    return out


class RoadWithEvents:
    """Base road + discrete events, with the ``RoadProfile`` interface.

    ``base``: a ``RoadProfile`` (from ``synthesize_road``), a
    :class:`MeasuredProfile`, any object with ``evaluate(x) -> (z, dz/dx)``,
    or ``None`` (flat road).  ``events``: :class:`RoadEvent` s (or a spec
    string for :func:`parse_events`).  ``period_m``: if given, the events
    repeat with this period (x is wrapped to [0, period) for them); they must
    then lie inside [0, period) and their steps must cancel (sum of step
    heights 0), else the road would not be periodic.
    """

    def __init__(self, base=None, events: Sequence[RoadEvent] | str = (), period_m: float | None = None):
        if isinstance(events, str):
            events = parse_events(events)
        self.base = base
        self.events = tuple(sorted(events, key=lambda e: e.position_m))
        self.period_m = None if period_m is None else float(period_m)
        if self.period_m is not None:
            P = self.period_m
            if not (math.isfinite(P) and P > 0):
                raise ParameterError('period_m', f'{period_m!r} must be finite and > 0 m')
            for e in self.events:
                if e.position_m < 0 or e.end_m > P:
                    raise ParameterError('period_m', f'event {e.spec()} does not lie inside [0, {P:g}] m')
            rise = sum(e.rise_m for e in self.events)
            if abs(rise) > 1e-12:
                raise ParameterError('period_m', f'the steps add up to {rise:g} m per period; '
                                     'repeating events need steps that cancel')
        self._starts = np.array([e.position_m for e in self.events])

    @property
    def seed(self):
        """Seed of the base road (None for a flat or measured base)."""
        return getattr(self.base, 'seed', None)

    def _event_x(self, x):
        return x if self.period_m is None else np.mod(x, self.period_m)

    def events_derivative(self, x_m, order: int = 0):
        """Sum of the events' d^order Z/dx^order at x (no base)."""
        x = np.asarray(x_m, dtype=float)
        xe = self._event_x(x)
        out = np.zeros(x.shape)
        if not self.events:
            return out if out.ndim else float(out)
        if x.ndim == 0:
            # scalar fast path (the publisher calls once per sample): only events around x cost numpy
            xv = float(xe)
            acc = 0.0
            for e in self.events:
                if xv <= e.position_m:
                    break          # sorted by leading edge
                if xv >= e.end_m:
                    if order == 0:
                        acc += e.rise_m
                else:
                    acc += float(e._local(np.array([xv - e.position_m]), order)[0])
            return acc
        for e in self.events:
            out += e.derivative(xe, order)
        return out

    def elevation(self, x_m):
        """Z_r(x) = base + events (m) at distances x (m)."""
        ev = self.events_derivative(x_m, 0)
        if self.base is None:
            return ev
        return self.base.evaluate(x_m)[0] + ev

    def slope(self, x_m):
        """dZ_r/dx (m/m) at distances x (m)."""
        ev = self.events_derivative(x_m, 1)
        if self.base is None:
            return ev
        return self.base.evaluate(x_m)[1] + ev

    def evaluate(self, x_m):
        """(Z_r(x) in m, dZ_r/dx in m/m) at distances x (m): base plus events."""
        z = self.events_derivative(x_m, 0)
        dz = self.events_derivative(x_m, 1)
        if self.base is not None:
            bz, bdz = self.base.evaluate(x_m)
            z, dz = bz + z, bdz + dz
        return z, dz

    __call__ = elevation

    def describe(self) -> dict:
        base = self.base
        if base is None:
            b = {'kind': 'flat'}
        elif hasattr(base, 'describe'):
            b = base.describe()
        else:
            b = {'kind': 'synthesized', 'psd': getattr(getattr(base, 'psd', None), 'name', None),
                 'seed': getattr(base, 'seed', None), 'length_m': getattr(base, 'length_m', None)}
        return {'base': b, 'events': [e.describe() for e in self.events], 'period_m': self.period_m}


# ---------------------------------------------------------------------------
# Measured profiles
# ---------------------------------------------------------------------------

def _pchip_slopes(x: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Fritsch-Carlson (PCHIP) knot slopes, as scipy.interpolate.PchipInterpolator."""
    from scipy.interpolate import PchipInterpolator
    return PchipInterpolator(x, z).derivative()(x)


def _hermite(xk, zk, dk, x, order):
    """Cubic Hermite interpolant of (xk, zk, dk) at x (inside [xk[0], xk[-1]]), derivative ``order``."""
    i = np.clip(np.searchsorted(xk, x, side='right') - 1, 0, xk.size - 2)
    h = xk[i + 1] - xk[i]
    t = (x - xk[i]) / h
    z0, z1, d0, d1 = zk[i], zk[i + 1], dk[i] * h, dk[i + 1] * h
    if order == 0:
        t2 = t * t
        omt = 1.0 - t
        return ((1 + 2 * t) * omt * omt * z0 + t * omt * omt * d0 + t2 * (3 - 2 * t) * z1
                + t2 * (t - 1) * d1)
    if order == 1:
        return ((6 * t * t - 6 * t) * z0 + (3 * t * t - 4 * t + 1) * d0 + (6 * t - 6 * t * t) * z1
                + (3 * t * t - 2 * t) * d1) / h
    return ((12 * t - 6) * z0 + (6 * t - 4) * d0 + (6 - 12 * t) * z1 + (6 * t - 2) * d1) / (h * h)


@dataclass(frozen=True, eq=False)
class MeasuredProfile(_ByDerivative):
    """A measured road profile with the ``RoadProfile`` interface (docs/road_events.md).

    Built by :func:`load_profile_csv` / :func:`parse_profile_csv` or directly
    from arrays: ``distance_m`` (strictly increasing), ``elevation_m``,
    ``mode`` ('stop' or 'loop'), ``interpolation`` ('spline', default, or 'pchip'),
    ``join_m`` (loop only; None = mean spacing), ``source`` (for messages).
    """

    distance_m: np.ndarray
    elevation_m: np.ndarray
    mode: str = 'stop'
    interpolation: str = 'spline'
    join_m: float | None = None
    source: str = '<array>'
    _knots: tuple = field(init=False, repr=False)

    def __post_init__(self):
        src = self.source
        x = np.array(self.distance_m, dtype=float).ravel()
        z = np.array(self.elevation_m, dtype=float).ravel()
        if self.mode not in PROFILE_MODES:
            raise ParameterError('profile_mode', f'{self.mode!r} is not allowed; allowed: one of '
                                 + ', '.join(PROFILE_MODES))
        if self.interpolation not in INTERPOLATIONS:
            raise ParameterError('interpolation', f'{self.interpolation!r} is not allowed; allowed: one of '
                                 + ', '.join(INTERPOLATIONS))
        if x.size != z.size:
            raise ParameterError(src, f'{x.size} distances but {z.size} elevations')
        need = 3 if self.mode == 'loop' else 2
        if x.size < need:
            raise ParameterError(src, f'{x.size} data row(s); mode {self.mode!r} needs at least {need}')
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(z))):
            raise ParameterError(src, 'distances and elevations must be finite')
        if np.any(np.diff(x) <= 0):
            k = int(np.argmax(np.diff(x) <= 0)) + 1
            raise ParameterError(src, f'distance {x[k]:g} m (row {k + 1}) is not greater than the previous '
                                 f'{x[k - 1]:g} m; distances must increase strictly')
        x.setflags(write=False)
        z.setflags(write=False)
        object.__setattr__(self, 'distance_m', x)
        object.__setattr__(self, 'elevation_m', z)
        if self.mode == 'loop':
            join = (x[-1] - x[0]) / (x.size - 1) if self.join_m is None else float(self.join_m)
            if not (math.isfinite(join) and join >= 0):
                raise ParameterError('join_m', f'{self.join_m!r} must be a finite length >= 0 m')
            object.__setattr__(self, 'join_m', join)
            if join == 0.0:
                tol = 1e-9 + 1e-9 * float(np.max(np.abs(z)))
                if abs(z[-1] - z[0]) > tol:
                    raise ParameterError(src, f'join_m = 0 needs the last elevation ({z[-1]:g} m) to repeat '
                                         f'the first ({z[0]:g} m); give join_m > 0 instead')
                x, z = x[:-1], z[:-1]
                period = float(self.distance_m[-1] - x[0])
            else:
                period = float(x[-1] - x[0] + join)
            xk = np.append(x, x[0] + period)
            zk = np.append(z, z[0])
            if self.interpolation == 'pchip':
                pad = min(3, x.size)
                xp = np.concatenate([x[-pad:] - period, xk, x[1:1 + pad] + period])
                zp = np.concatenate([z[-pad:], zk, z[1:1 + pad]])
                dk = _pchip_slopes(xp, zp)[pad:pad + xk.size]
                dk[-1] = dk[0]
            else:
                from scipy.interpolate import CubicSpline
                dk = CubicSpline(xk, zk, bc_type='periodic')(xk, 1)
            object.__setattr__(self, '_knots', (xk, zk, dk, period))
        else:
            if self.join_m is not None:
                raise ParameterError('join_m', "applies to mode 'loop' only")
            if self.interpolation == 'pchip':
                dk = _pchip_slopes(x, z)
            else:
                from scipy.interpolate import CubicSpline
                dk = CubicSpline(x, z, bc_type='clamped')(x, 1)
            dk = np.array(dk, dtype=float)
            dk[0] = dk[-1] = 0.0
            object.__setattr__(self, '_knots', (x, z, dk, None))

    # ---- geometry
    @property
    def start_m(self) -> float:
        return float(self.distance_m[0])

    @property
    def end_m(self) -> float:
        return float(self.distance_m[-1])

    @property
    def period_m(self) -> float | None:
        """Loop period P (m), None in 'stop' mode."""
        return self._knots[3]

    @property
    def join_slope(self) -> float | None:
        """(z_first - z_last) / join_m, the mean slope across the loop join (None unless looping)."""
        if self.mode != 'loop' or self.join_m == 0:
            return None if self.mode != 'loop' else 0.0
        return float((self.elevation_m[0] - self.elevation_m[-1]) / self.join_m)

    def derivative(self, x_m, order: int = 0):
        """d^order Z/dx^order of the interpolated profile at distances x (m)."""
        x = np.asarray(x_m, dtype=float)
        xk, zk, dk, period = self._knots
        if period is not None:
            xw = xk[0] + np.mod(x - xk[0], period)
            out = _hermite(xk, zk, dk, xw, order)
        else:
            xc = np.clip(x, xk[0], xk[-1])
            out = _hermite(xk, zk, dk, xc, order)
            if order == 0:
                out = np.where(x <= xk[0], zk[0], np.where(x >= xk[-1], zk[-1], out))
            else:
                out = np.where((x <= xk[0]) | (x >= xk[-1]), 0.0, out)
        out = np.asarray(out, dtype=float)
        return out if out.ndim else float(out)

    def __call__(self, x_m):
        return self.derivative(x_m, 0)

    def describe(self) -> dict:
        d = np.diff(self.distance_m)
        out = {'kind': 'measured', 'source': self.source, 'mode': self.mode,
               'interpolation': self.interpolation, 'rows': int(self.distance_m.size),
               'start_m': self.start_m, 'end_m': self.end_m,
               'min_spacing_m': float(d.min()), 'max_spacing_m': float(d.max())}
        if self.mode == 'loop':
            out.update(period_m=self.period_m, join_m=self.join_m, join_slope=self.join_slope)
        return out


def parse_profile_csv(text: str, source: str = '<text>', **kwargs) -> MeasuredProfile:
    """Parse the CSV text of ``docs/road_profile_csv.md`` into a :class:`MeasuredProfile`.

    ``kwargs`` go to :class:`MeasuredProfile` (mode, interpolation, join_m).
    Errors raise ``ParameterError`` named ``source:line``.
    """
    header_seen = False
    xs, zs, lines = [], [], []
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if lineno == 1:
            line = line.lstrip('\ufeff')
        if not line or line.startswith('#'):
            continue
        where = f'{source}:{lineno}'
        cells = [c.strip() for c in line.split(',')]
        if not header_seen:
            if tuple(c.lower() for c in cells) != PROFILE_CSV_HEADER:
                raise ParameterError(where, f'expected the header line {",".join(PROFILE_CSV_HEADER)!r}, '
                                     f'got {line!r}')
            header_seen = True
            continue
        if len(cells) != 2:
            raise ParameterError(where, f'expected 2 comma-separated values distance_m,elevation_m, '
                                 f'got {len(cells)} in {line!r}')
        vals = [_finite(where, label, c) for label, c in zip(PROFILE_CSV_HEADER, cells)]
        for label, v, lim in zip(PROFILE_CSV_HEADER, vals, (MAX_EVENT_POSITION_M, MAX_PROFILE_ELEVATION_M)):
            if abs(v) > lim:        # (1e308 m passed, overflowed the r.m.s. and raised in the road summary)
                raise ParameterError(where, f'{label} {v:g} m is outside the allowed range [{-lim:g}, {lim:g}] m')
        if xs and vals[0] <= xs[-1]:
            raise ParameterError(where, f'distance {vals[0]:g} m is not greater than {xs[-1]:g} m on line '
                                 f'{lines[-1]}; distances must increase strictly')
        if xs and vals[0] - xs[-1] < MIN_PROFILE_SPACING_M:   # (1e-12 m: a slope of 1e10, a_w 2e11 m/s^2)
            raise ParameterError(where, f'distance {vals[0]:g} m is {vals[0] - xs[-1]:g} m after line {lines[-1]}: '
                                 f'samples are at least {MIN_PROFILE_SPACING_M:g} m apart')
        xs.append(vals[0])
        zs.append(vals[1])
        lines.append(lineno)
    if not header_seen:
        raise ParameterError(source, f'no header line {",".join(PROFILE_CSV_HEADER)!r} (empty file?)')
    mode = kwargs.get('mode', 'stop')
    need = 3 if mode == 'loop' else 2
    if len(xs) < need:
        raise ParameterError(source, f'{len(xs)} data row(s); mode {mode!r} needs at least {need}')
    return MeasuredProfile(np.array(xs), np.array(zs), source=source, **kwargs)


def load_profile_csv(path: str | Path, mode: str = 'stop', interpolation: str = 'spline',
                     join_m: float | None = None) -> MeasuredProfile:
    """Read a road profile CSV file (``docs/road_profile_csv.md``); see :class:`MeasuredProfile`.

    Raises ``ParameterError`` naming the file (and line) for unreadable or bad files.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding='utf-8')
    except OSError as exc:
        raise ParameterError(str(p), f'cannot read road profile: {exc.strerror or exc}') from None
    except UnicodeDecodeError:
        raise ParameterError(str(p), 'not a UTF-8 text file') from None
    return parse_profile_csv(text, str(p), mode=mode, interpolation=interpolation, join_m=join_m)


# ---------------------------------------------------------------------------
# The road of the publisher's parameters
# ---------------------------------------------------------------------------

def road_from_values(values: Mapping, *, synthesize: bool = True):
    """The road for the flat ``road.*`` parameter values (what road_profile_publisher samples).

    Keys used: ``road.model`` ('thesis', 'A'..'H', or 'none' = flat),
    ``road.length``, ``road.seed``, ``road.n_min``, ``road.n_max`` (the
    synthesized road exactly as ``nodes.road_profile.build_road``:
    ``synthesize_road(road_psd_from_model(model), length, 0.2 / n_max, seed,
    n_min, n_max)``), and optionally ``road.events`` (spec string, '' none),
    ``road.profile_csv`` (path, '' none: a measured profile *replaces* the
    synthesized road), ``road.profile_mode`` ('stop' | 'loop'),
    ``road.profile_interpolation`` ('spline' | 'pchip').

    Returns the plain ``RoadProfile`` when there is neither an event nor a
    profile (bit-identical to ``build_road``), otherwise a
    :class:`RoadWithEvents`.  ``synthesize=False`` skips the synthesis (flat base).
    """
    from .road import MAX_SYNTHESIS_SAMPLES, road_psd_from_model, synthesize_road
    events = parse_events(values.get('road.events', '') or '', name='road.events')
    csv = values.get('road.profile_csv', '') or ''
    mode = values.get('road.profile_mode', 'stop') or 'stop'
    if mode not in PROFILE_MODES:
        raise ParameterError('road.profile_mode', f'{mode!r} is not allowed; allowed: one of '
                             + ', '.join(PROFILE_MODES))
    interp = values.get('road.profile_interpolation', 'spline') or 'spline'
    if interp not in INTERPOLATIONS:
        raise ParameterError('road.profile_interpolation', f'{interp!r} is not allowed; allowed: one of '
                             + ', '.join(INTERPOLATIONS))
    model = values.get('road.model', 'thesis')
    if csv:
        base = load_profile_csv(csv, mode=mode, interpolation=interp)
    elif model == 'none' or not synthesize:
        base = None
    else:
        n_min, n_max = check_road_band(values)
        length = float(values['road.length'])
        if length * n_min < 1.0:
            raise ParameterError('road.length', f'{length:g} m is shorter than one wavelength of '
                                 f'road.n_min = {n_min:g} cycle/m')
        n_grid = length * n_max / 0.2             # the grid below, before anything is allocated
        if n_grid > MAX_SYNTHESIS_SAMPLES + 0.5:
            raise ParameterError('road.n_max', f'{n_max:g} cycle/m over road.length = {length:g} m needs '
                                 f'{n_grid:.4g} synthesis samples (5 samples per cycle of road.n_max); '
                                 f'allowed at most {MAX_SYNTHESIS_SAMPLES:.0e}, i.e. road.length * road.n_max '
                                 f'<= {0.2 * MAX_SYNTHESIS_SAMPLES:g}: lower road.n_max or shorten road.length')
        base = synthesize_road(road_psd_from_model(model), length, 0.2 / n_max, int(values['road.seed']),
                               n_min, n_max)
    if not events and base is not None and not csv:
        return base
    return RoadWithEvents(base, events)


# ---------------------------------------------------------------------------
# Plausibility
# ---------------------------------------------------------------------------

#: beyond these a profile is not a road surface: elevation about its mean (m), slope dZ_r/dx (-)
PLAUSIBLE_ELEVATION_M = 2.0
PLAUSIBLE_SLOPE = 3.0


def plausibility_warnings(z, slope=None, what: str = 'road', about_mean: bool = True) -> list[str]:
    """Warnings (with the numbers) for elevations or slopes no road surface has.

    A road profile varies by centimetres about its mean, by decimetres on the
    worst ISO 8608 class over kilometres; its slope stays below 1 except at
    steps and the edges of potholes.  A profile in millimetres read as metres
    (elevations of 5-50 'm', slopes in the tens) or a wrong column trips these.
    Elevations are taken about their mean (a whole profile), or as they are
    (``about_mean=False``: a few samples of a stream, which the model takes as
    elevations under the static equilibrium of the start).
    """
    out = []
    z = np.asarray(z, float).ravel()
    z = z[np.isfinite(z)]
    if z.size:
        dev = float(np.max(np.abs(z - np.mean(z) if about_mean else z)))
        if dev > PLAUSIBLE_ELEVATION_M:
            out.append(f'{what}: elevations reach {dev:.4g} m{" from their mean" if about_mean else ""} (range '
                       f'{z.min():.4g} .. {z.max():.4g} m); a road surface stays within {PLAUSIBLE_ELEVATION_M:g} m: '
                       'a profile in mm read as m?')
    if slope is not None:
        s = np.asarray(slope, float)
        s = s[np.isfinite(s)]
        if s.size and float(np.max(np.abs(s))) > PLAUSIBLE_SLOPE:
            out.append(f'{what}: slopes reach {float(np.max(np.abs(s))):.4g} (|dZ_r/dx|); a road surface stays '
                       f'below {PLAUSIBLE_SLOPE:g}: a profile in mm read as m, or a wrong distance column?')
    return out
