"""Model parameters of the hybrid quarter car (Saeedi 2012, ch. 2-4 and 6).

One schema serves the offline model, the ROS nodes (as parameter descriptors)
and the YAML files in ``config/``: every parameter has a dotted name, a default,
a unit, a description and an allowed range (:data:`SPECS`).

Values of the thesis
--------------------
Tire (sec. 2.2): p = 206910 Pa, rho = 1200 kg/m^3, E = 4.9e8 Pa, b = 0.16 m,
h = 0.008 m, a = 0.32 m.  Vehicle (sec. 4.2): m_s = 200 kg, m_w = 30 kg.

Corrections to the printed values (see README, "Thesis errata"):

* Suspension stiffness: the thesis prints k = 17800 N/m (eq. 4.28 and below)
  but its tables need **k = 18000 N/m**: the mode captions of Figs. 5.4-5.7
  satisfy Z_s/Z_u = k/(k - m_s w^2) only for k/m_s = 90 1/s^2, and Tables 4.1
  and 5.1 reproduce with 18000 and not with 17800.
* Suspension damping of chapter 6, never printed: **c = 1600 N s/m** (the real
  parts of rows 1, 2 and 4 of Table 6.1).
* The 2-DOF comparison model of Table 6.2 uses m_u = 42 kg and
  k_t = 180000 N/m (see :mod:`ros2_tire_ride.model.quarter_car`).
"""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

__all__ = [
    'ParameterError', 'ParameterSpec', 'SPECS', 'TireParameters', 'VehicleParameters',
    'HybridParameters', 'load_parameter_file', 'read_parameter_file', 'ParameterFile', 'flatten_ros_yaml',
    'validate_value', 'check_known', 'closest_name', 'NODE_PARAMETERS', 'hybrid_from_flat', 'THESIS_TIRE',
    'THESIS_VEHICLE',
]


class ParameterError(ValueError):
    """A parameter value is missing, of the wrong type, or outside its allowed range.

    The message always names the parameter and its allowed range.
    """

    def __init__(self, name: str, message: str):
        super().__init__(f'{name}: {message}')
        self.name, self.problem = name, message

    def renamed(self, name: str, note: str = '') -> ParameterError:
        """The same problem under another name (a command-line option checked as the parameter it sets)."""
        return ParameterError(name, self.problem + note)


@dataclass(frozen=True)
class ParameterSpec:
    """Schema entry for one parameter (shared by the YAML loader and the ROS nodes)."""

    name: str
    default: Any
    unit: str
    description: str
    minimum: float | None = None
    maximum: float | None = None
    choices: tuple[str, ...] | None = None
    min_exclusive: bool = True  # physical quantities are strictly positive by default

    @property
    def range_text(self) -> str:
        if isinstance(self.default, bool):
            return 'true or false'
        if isinstance(self.default, str) and self.choices is None:
            return 'any text'
        if self.choices is not None:
            return 'one of ' + ', '.join(self.choices)
        integer = isinstance(self.default, int)
        lo = '-inf' if self.minimum is None else (f'{self.minimum:d}' if integer else f'{self.minimum:g}')
        hi = 'inf' if self.maximum is None else (f'{self.maximum:d}' if integer else f'{self.maximum:g}')
        left = '(' if (self.min_exclusive or self.minimum is None) else '['
        return f'{left}{lo}, {hi}]'


def _p(name, default, unit, description, minimum=None, maximum=None, *, choices=None,
       min_exclusive=True):
    return ParameterSpec(name, default, unit, description, minimum, maximum,
                         tuple(choices) if choices else None, min_exclusive)


# Realistic tread-band damping: a Kelvin-Voigt retardation time eta gives a
# modal damping ratio zeta ~ omega * eta / 2 for the ring's elastic modes.
# eta = 1.2e-4 s puts zeta at about 3 % near 80 Hz (500 rad/s), inside the
# 1-5 % range measured for the belt modes of passenger-car radial tires
# (Kindt, Sas & Desmet, "Measurement and analysis of rolling tire vibrations",
# Optics and Lasers in Engineering 47, 2009; Pacejka, "Tire and Vehicle
# Dynamics", 3rd ed., sec. 9.2).  The thesis has no tire damping: eta = 0.
DEFAULT_ETA = 1.2e-4

SPECS: dict[str, ParameterSpec] = {s.name: s for s in [
    # road / speed
    _p('speed', 19.2, 'm/s', 'forward speed v; omega_bar = v / a', 0.0, 100.0, min_exclusive=False),
    _p('road.model', 'thesis', '', "road PSD: 'thesis' smooth road (eq. 6.16), ISO 8608 class A..H, "
       "or 'none' (flat: events or a measured profile only)",
       choices=('thesis', 'A', 'B', 'C', 'D', 'E', 'F', 'G', 'H', 'none')),
    _p('road.seed', 1, '', 'seed of the road synthesis (same road at every speed)', 0, 2**31 - 1,
       min_exclusive=False),
    _p('road.sample_rate', 1000.0, 'Hz', 'road-profile publish rate', 1.0, 20000.0),
    _p('road.length', 20000.0, 'm', 'length of the synthesized road before it repeats', 10.0, 1e6),
    _p('road.n_min', 0.01, 'cycle/m', 'lowest spatial frequency synthesized', 1e-4, 10.0),
    _p('road.n_max', 10.0, 'cycle/m', 'highest spatial frequency synthesized', 1e-3, 1000.0),
    _p('road.events', '', '', "discrete events on the road, 'kind@position:height:length,...' "
       "(kind: bump, pothole, cleat, step; m), see model/road_events.py"),
    _p('road.profile_csv', '', '', 'measured profile (CSV distance_m,elevation_m, docs/road_profile_csv.md) '
       'replacing the synthesized road; empty: none'),
    _p('road.profile_mode', 'stop', '', 'at the end of a measured profile: stop (hold) or loop',
       choices=('stop', 'loop')),
    _p('road.profile_interpolation', 'spline', '', 'interpolation of a measured profile',
       choices=('spline', 'pchip')),
    # tire (ring), sec. 2.2
    _p('tire.a', 0.32, 'm', 'ring radius a', 0.05, 2.0),
    _p('tire.b', 0.16, 'm', 'tire (ring) width b', 0.01, 2.0),
    _p('tire.h', 0.008, 'm', 'ring thickness h', 1e-4, 0.2),
    _p('tire.rho', 1200.0, 'kg/m^3', 'density of the tire material rho', 1.0, 20000.0),
    _p('tire.E', 4.9e8, 'Pa', 'modulus of elasticity E', 1e5, 1e12),
    _p('tire.p', 206910.0, 'Pa', 'inflation pressure p', 0.0, 2e6, min_exclusive=False),
    _p('tire.eta', DEFAULT_ETA, 's', 'tread-band Kelvin-Voigt damping (retardation time); 0 = thesis',
       0.0, 1e-2, min_exclusive=False),
    # vehicle, sec. 4.2 and 6.2
    _p('vehicle.m_s', 200.0, 'kg', 'sprung mass m_s', 1.0, 1e5),
    # the hub is a mass of its own in the model (its mass matrix is singular at m_w = 0, ill-conditioned
    # far below the ring's m_t ~ 3 kg): a wheel, hub and brake weigh tens of kg, 0.1 kg is a generous floor
    _p('vehicle.m_w', 30.0, 'kg', 'wheel (hub) mass m_w, without the ring', 0.1, 1e4, min_exclusive=False),
    _p('vehicle.k', 18000.0, 'N/m', 'suspension stiffness k', 1.0, 1e8),
    _p('vehicle.c', 1600.0, 'N s/m', 'suspension damping c', 0.0, 1e6, min_exclusive=False),
    # model discretization
    _p('model.harmonics', 10, '', 'highest ring harmonic n of the Galerkin basis (eq. 4.8)', 0, 60,
       min_exclusive=False),
    _p('model.max_frequency', 6000.0, 'rad/s', 'modes with |eigenvalue| above this are truncated '
       '(static correction keeps their stiffness)', 10.0, 1e6),
    _p('model.integration_rate', 2000.0, 'Hz', 'fixed integration rate of the discretized modal model',
       10.0, 100000.0),
    _p('model.publish_rate', 200.0, 'Hz', 'rate of the ride/* outputs (must divide the integration rate)',
       1.0, 100000.0),
    _p('model.speed_tolerance', 0.1, 'm/s', 'speed change that triggers a model rebuild', 1e-6, 100.0),
    _p('model.max_gap', 1.0, 's', 'road gap (or backwards jump) that restarts the integration', 1e-3, 3600.0),
    # spectral analysis
    _p('spectral.window', 30.0, 's', 'sliding window length (or exponential time constant)', 0.01, 3600.0),
    _p('spectral.averaging', 'sliding', '', 'sliding window or exponentially weighted mean squares',
       choices=('sliding', 'exponential')),
    _p('spectral.report_rate', 1.0, 'Hz', 'rate of ride/statistics', 0.01, 1000.0),
    _p('spectral.spectrum_rate', 0.2, 'Hz', 'rate of ride/spectrum (Welch)', 0.001, 100.0),
    _p('spectral.segment_length', 8192, 'samples', 'Welch segment length (of the integration-rate samples)',
       16, 1 << 20),
    # road roughness of road/profile (spectral_analysis_node, model/roughness.py)
    _p('roughness.segment_length', 100.0, 'm', 'road/roughness: IRI and ISO 8608 class per segment of this '
       'length of road (ISO 8608 needs about 50 m and more)', 1.0, 1e5, min_exclusive=False),
    # simulated sensors (hybrid_model_node) and the virtual sensor (ride_observer_node); the defaults are
    # those of model/sensors.py: an Analog Devices ADXL313 (AEC-Q100) accelerometer, Z axis
    _p('sensors.imu', False, '', 'hybrid_model_node: publish imu/data (body IMU, sensor_msgs/Imu)'),
    _p('sensors.hub', False, '', 'hybrid_model_node: publish hub/imu (hub vertical accelerometer)'),
    _p('sensors.travel', False, '', 'hybrid_model_node: publish suspension/travel (sensor_msgs/JointState)'),
    _p('sensors.rate', 200.0, 'Hz', 'sensor (and observer) rate; must divide model.integration_rate', 1.0, 10000.0),
    _p('sensors.seed', 1, '', 'seed of the simulated sensor noise', 0, 2**31 - 1, min_exclusive=False),
    _p('sensors.accel_density', 250e-6 * 9.80665, 'm/s^2/sqrt(Hz)', 'accelerometer noise density '
       '(ADXL313 Z axis: 250 ug/sqrt(Hz))', 0.0, 1.0, min_exclusive=False),
    _p('sensors.accel_bias', 75e-3 * 9.80665, 'm/s^2', 'accelerometer turn-on bias, standard deviation '
       '(ADXL313: 75 mg)', 0.0, 10.0, min_exclusive=False),
    _p('sensors.accel_bias_walk', 3.0e-4, 'm/s^2/sqrt(s)', 'accelerometer bias instability, random-walk '
       'intensity', 0.0, 1.0, min_exclusive=False),
    _p('sensors.travel_noise', 1e-4, 'm', 'suspension-travel sensor noise per sample', 0.0, 0.1,
       min_exclusive=False),
    _p('observer.sensors', 'body', '', 'sensors the observer uses', choices=('body', 'body+hub', 'body+travel')),
    _p('observer.lag', 0.025, 's', 'fixed lag of the published estimates (0: the filter, no lag)', 0.0, 0.5,
       min_exclusive=False),
    _p('observer.speed_source', 'road', '', "speed from road/profile (the simulated suite) or odom "
       "(nav_msgs/Odometry twist.linear.x)", choices=('road', 'odom')),
    # the road publisher as the suite's clock (read-only at runtime)
    _p('publish_clock', False, '', 'drive /clock with simulated time (the other nodes set use_sim_time)'),
    _p('clock_rate', 1.0, '', 'with publish_clock: the most simulated seconds per wall second; 0 = as fast '
       'as the slowest lockstep consumer allows', 0.0, 1000.0, min_exclusive=False),
    _p('publish_period', 0.005, 's', 'road/profile carries one block of samples per publish period '
       '(1 / model.publish_rate or a divisor: each output has its road as soon as it is due)', 1e-4, 1.0),
    _p('wait_for_subscribers', 0, '', 'hold the first block (and /clock) until road/profile has this many '
       'matched subscriptions', 0, 10000, min_exclusive=False),
    _p('lockstep.consumers', 0, '', 'with publish_clock: hold the start until this many consumers have '
       'joined on /lockstep', 0, 10000, min_exclusive=False),
    _p('lockstep.lead', 0.2, 's', 'with publish_clock: simulated time runs at most this far ahead of the '
       'slowest lockstep consumer', 0.05, 60.0),
    _p('lockstep.timeout', 20.0, 's', 'with publish_clock: a consumer that does not progress for this long '
       '(wall time) while the clock waits for it is left behind, with an error', 0.5, 3600.0),
    _p('end_time', 0.0, 's', 'with publish_clock: stop the drive after the sample at this simulated time '
       '(0: never)', 0.0, 1e9, min_exclusive=False),
]}


def validate_value(name: str, value: Any) -> Any:
    """Check ``value`` against the schema entry ``name``; return it in the schema's type.

    Raises :class:`ParameterError` naming the parameter and its allowed range.
    """
    spec = SPECS.get(name)
    if spec is None:
        raise ParameterError(name, 'unknown parameter')
    if name == 'road.model' and isinstance(value, str):
        from .road import road_model_name  # one grammar: 'C' or 'iso8608:C', any case
        value = road_model_name(value, name)
    if spec.choices is not None:
        text = str(value)
        if text not in spec.choices:
            raise ParameterError(name, f'{value!r} is not allowed; allowed: {spec.range_text}')
        return text
    if isinstance(spec.default, bool):
        if not isinstance(value, bool):
            raise ParameterError(name, f'{value!r} is not a boolean; allowed: {spec.range_text}')
        return value
    if isinstance(spec.default, str):            # free text (file names, event specs)
        if not isinstance(value, str):
            raise ParameterError(name, f'{value!r} is not a string')
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(name, f'{value!r} is not a number; allowed range {spec.range_text} {spec.unit}')
    if isinstance(value, float) and not math.isfinite(value):
        raise ParameterError(name, f'{value!r} is not finite; allowed range {spec.range_text} {spec.unit}')
    if isinstance(spec.default, int) and not isinstance(spec.default, bool):
        if isinstance(value, float):              # a whole float is an integer (an int is one already,
            if not value.is_integer():            # however large: the range below refuses it)
                raise ParameterError(name, f'{value!r} is not an integer; allowed range {spec.range_text}')
            value = int(value)
    else:
        try:
            value = float(value)
        except OverflowError:                     # an int too large for a float
            raise ParameterError(name, f'{value!r} is outside the allowed range {spec.range_text} '
                                 f'{spec.unit}') from None
    lo, hi = spec.minimum, spec.maximum
    if lo is not None and (value < lo or (spec.min_exclusive and value == lo)):
        raise ParameterError(name, f'{value!r} is outside the allowed range {spec.range_text} {spec.unit}')
    if hi is not None and value > hi:
        raise ParameterError(name, f'{value!r} is outside the allowed range {spec.range_text} {spec.unit}')
    return value


@dataclass(frozen=True)
class TireParameters:
    """Ring tire of chapter 2: geometry, material, inflation and tread-band damping.

    Attributes (SI): a ring radius m, b width m, h thickness m, rho density
    kg/m^3, E modulus Pa, p inflation pressure Pa, eta Kelvin-Voigt
    retardation time s (0 in the thesis).
    """

    a: float = 0.32
    b: float = 0.16
    h: float = 0.008
    rho: float = 1200.0
    E: float = 4.9e8
    p: float = 206910.0
    eta: float = 0.0

    def __post_init__(self):
        for f in dataclasses.fields(self):
            validate_value('tire.' + f.name, getattr(self, f.name))

    @property
    def A(self) -> float:
        """Cross-section area b*h, m^2."""
        return self.b * self.h

    @property
    def I(self) -> float:  # noqa: E743 - the thesis's symbol
        """Second moment of area b*h^3/12, m^4."""
        return self.b * self.h ** 3 / 12.0

    @property
    def m_t(self) -> float:
        """Ring (tread band) mass m_t = 2*pi*a*rho*A, kg."""
        return 2.0 * math.pi * self.a * self.rho * self.A

    def N0(self, omega_bar: float) -> float:
        """Hoop tension from inflation and rotation, eq. (2.1): N0 = a b p + rho A a^2 omega_bar^2, N."""
        return self.a * self.b * self.p + self.rho * self.A * self.a ** 2 * omega_bar ** 2

    @property
    def critical_omega_bar(self) -> float:
        """Speed where EA/a^2 - rho A omega_bar^2 vanishes (denominator of eq. 2.2), rad/s."""
        return math.sqrt(self.E / self.rho) / self.a

    def u0(self, omega_bar: float) -> float:
        """Static radial expansion from inflation and rotation, eq. (2.2), m."""
        EA, rA = self.E * self.A, self.rho * self.A
        den = EA / self.a ** 2 - rA * omega_bar ** 2
        return (self.p * self.b + rA * self.a * omega_bar ** 2) / den


@dataclass(frozen=True)
class VehicleParameters:
    """Quarter-car body and suspension (sec. 4.2, 6.2): m_s kg, m_w kg, k N/m, c N s/m."""

    m_s: float = 200.0
    m_w: float = 30.0
    k: float = 18000.0
    c: float = 0.0

    def __post_init__(self):
        for f in dataclasses.fields(self):
            validate_value('vehicle.' + f.name, getattr(self, f.name))


THESIS_TIRE = TireParameters()
THESIS_VEHICLE = VehicleParameters()


@dataclass(frozen=True)
class HybridParameters:
    """Tire + vehicle + speed: everything the hybrid quarter car needs.

    ``omega_bar`` (rad/s) is the tire's angular velocity, v = omega_bar * a.
    It must stay below the ring's critical speed (eq. 2.2).
    """

    tire: TireParameters = field(default_factory=TireParameters)
    vehicle: VehicleParameters = field(default_factory=VehicleParameters)
    omega_bar: float = 0.0

    def __post_init__(self):
        if not (isinstance(self.omega_bar, (int, float)) and math.isfinite(self.omega_bar)):
            raise ParameterError('omega_bar', f'{self.omega_bar!r} is not a finite number')
        if self.omega_bar < 0:
            raise ParameterError('omega_bar', f'{self.omega_bar!r} is negative; allowed range '
                                 f'[0, {self.tire.critical_omega_bar:.6g}) rad/s')
        if self.omega_bar >= self.tire.critical_omega_bar:
            raise ParameterError(
                'omega_bar', f'{self.omega_bar:g} rad/s (speed {self.speed:g} m/s) is at or above the '
                f'ring critical speed sqrt(E/rho)/a = {self.tire.critical_omega_bar:.6g} rad/s '
                f'(EA/a^2 - rho A omega_bar^2 must stay > 0, eq. 2.2); allowed range '
                f'[0, {self.tire.critical_omega_bar:.6g}) rad/s')

    @property
    def speed(self) -> float:
        """Forward speed v = omega_bar * a, m/s."""
        return self.omega_bar * self.tire.a

    @property
    def N0(self) -> float:
        return self.tire.N0(self.omega_bar)

    def with_speed(self, speed: float) -> HybridParameters:
        """Same tire and vehicle at forward speed ``speed`` (m/s)."""
        return dataclasses.replace(self, omega_bar=float(speed) / self.tire.a)

    def with_omega_bar(self, omega_bar: float) -> HybridParameters:
        return dataclasses.replace(self, omega_bar=float(omega_bar))


# ---------------------------------------------------------------- YAML files

def flatten_ros_yaml(doc: Mapping[str, Any]) -> dict[str, Any]:
    """Flatten a ROS 2 parameter file into ``{dotted.name: value}``.

    Accepts the ``--params-file`` layout (``/**: {ros__parameters: {...}}`` or
    ``node_name: {ros__parameters: ...}``, node names also nested under their
    namespaces; all sections are merged, later ones win) or a plain mapping.
    In the ROS layout every top-level key must be such a section (anything
    beside them would be silently ignored by ROS: a ParameterError naming it),
    and ``ros__parameters`` a mapping (or empty).
    """
    def walk(prefix, node, out):
        for key, val in node.items():
            name = f'{prefix}.{key}' if prefix else str(key)
            if isinstance(val, Mapping):
                walk(name, val, out)
            else:
                out[name] = val
        return out

    def has_section(node) -> bool:
        return isinstance(node, Mapping) and ('ros__parameters' in node
                                              or any(has_section(v) for v in node.values()))

    def sections(where: str, node: Mapping, out: list):
        """The ``ros__parameters`` bodies under ``node`` (a node section or a namespace of them)."""
        if 'ros__parameters' in node:
            extra = [str(k) for k in node if k != 'ros__parameters']
            if extra:
                raise ParameterError(f'{where}.{extra[0]}', 'beside ros__parameters: a node section holds '
                                     'only ros__parameters (its parameters go inside it)')
            body = node['ros__parameters']
            if body is None:                      # an empty section
                return
            if not isinstance(body, Mapping):
                raise ParameterError(f'{where}.ros__parameters', f'{body!r} is not a mapping of parameters '
                                     '(name: value)')
            out.append(body)
            return
        for key, val in node.items():
            name = f'{where}/{key}'
            if not has_section(val):
                raise ParameterError(name, 'not a node section: beside the node sections '
                                     '(node_name: {ros__parameters: {...}}) a ROS parameter file has no '
                                     'other keys')
            sections(name, val, out)

    if not any(has_section(v) for v in doc.values()):      # a plain mapping of parameters
        return walk('', doc, {})
    bodies: list = []
    for key, val in doc.items():
        if not has_section(val):
            raise ParameterError(str(key), 'not a node section: beside the node sections '
                                 '(node_name: {ros__parameters: {...}}) a ROS parameter file has no other '
                                 'top-level keys (ROS would ignore it)')
        sections(str(key), val, bodies)
    flat: dict[str, Any] = {}
    for body in bodies:
        walk('', body, flat)
    return flat


def check_road_band(values: Mapping) -> tuple:
    """(n_min, n_max) of ``road.n_min`` < ``road.n_max`` (cycle/m), or ParameterError naming road.n_min: the
    band of the road PSD every user of the road (synthesis, prediction, observer prior) needs."""
    n_min, n_max = float(values['road.n_min']), float(values['road.n_max'])
    if not n_min < n_max:
        raise ParameterError('road.n_min', f'{n_min:g} must be below road.n_max = {n_max:g} cycle/m')
    return n_min, n_max


def check_rates(values: Mapping) -> None:
    """``model.publish_rate`` and ``sensors.rate`` must divide ``model.integration_rate`` (the outputs and the
    readings sit on knots), or ParameterError naming the one that does not."""
    fs = float(values['model.integration_rate'])
    for name in ('model.publish_rate', 'sensors.rate'):
        ratio = fs / float(values[name])
        if abs(ratio - round(ratio)) > 1e-9:
            raise ParameterError(name, f'{float(values[name]):g} Hz must divide model.integration_rate = {fs:g} Hz')


#: parameters of single nodes and of ROS itself that a parameter file may set beside the schema's
NODE_PARAMETERS = frozenset({'frame_id', 'contact_frame_id', 'imu_frame_id', 'hub_frame_id', 'road_frame_id',
                             'use_sim_time', 'strict_parameters'})


def _edit_distance(a: str, b: str) -> int:
    """Levenshtein distance (insertions, deletions, substitutions) of ``a`` and ``b``."""
    prev = list(range(len(b) + 1))
    for i, ca in enumerate(a, 1):
        cur = [i]
        for j, cb in enumerate(b, 1):
            cur.append(min(prev[j] + 1, cur[j - 1] + 1, prev[j - 1] + (ca != cb)))
        prev = cur
    return prev[-1]


def _section(name: str) -> str:
    return name.split('.', 1)[0] if '.' in name else ''


def closest_name(name: str) -> str | None:
    """The known parameter name closest to a misspelled ``name`` (None if nothing is close).

    The nearest by edit distance (Levenshtein, on the whole dotted name; a name that differs in case
    only first), ties going to a name of the same section (``road.n_mai``: ``road.n_max``, not
    ``road.n_min``); close means at most 2 edits, or 40 % of the name's length.  Failing that, a name with
    the same leaf (``K`` for ``vehicle.k``).
    """
    known = list(SPECS) + sorted(NODE_PARAMETERS)
    lower = {k.lower(): k for k in known}
    if name.lower() in lower:
        return lower[name.lower()]
    sec = _section(name)
    best = min(known, key=lambda k: (_edit_distance(name, k), _section(k) != sec))
    if _edit_distance(name, best) <= max(2, int(0.4 * len(name))):
        return best
    leaf = name.rsplit('.', 1)[-1].lower()
    hit = [k for k in known if k.rsplit('.', 1)[-1].lower() == leaf]
    return hit[0] if hit else None


def check_known(names) -> None:
    """Raise ParameterError for the first name neither in the schema nor a node's own parameter."""
    for name in names:
        if name in SPECS or name in NODE_PARAMETERS or name.startswith('qos_overrides.'):
            continue
        near = closest_name(name)
        raise ParameterError(name, 'unknown parameter' + (f'; did you mean {near}?' if near else '')
                             + ' (the parameters are listed in ros2_tire_ride/model/parameters.py SPECS)')


@dataclass
class ParameterFile:
    """A parameter file read: ``values`` (every schema parameter) and ``defaulted`` (names not in the file)."""

    path: Path
    values: dict
    defaulted: tuple

    def default_note(self, names=None) -> str | None:
        """One line naming the parameters (of ``names``, default all) that took their defaults."""
        missing = [n for n in self.defaulted if names is None or n in names]
        if not missing:
            return None
        return (f'{self.path}: not set, using the defaults: '
                + ', '.join(f'{n} = {SPECS[n].default!r}' for n in missing))


def _unique_keys_loader():
    """yaml's SafeLoader refusing a key given twice in one mapping (it kept the last and dropped the other
    without a word: two ``tire:`` blocks set only the second's values)."""
    import yaml

    class Loader(yaml.SafeLoader):
        def construct_mapping(self, node, deep=False):
            seen = {}
            for key_node, _ in node.value:
                key = self.construct_object(key_node, deep=deep)
                try:
                    hash(key)
                except TypeError:
                    continue                  # (SafeLoader refuses it with its own message below)
                if key in seen:
                    raise yaml.constructor.ConstructorError(
                        None, None, f'key {key!r} given twice (lines {seen[key] + 1} and '
                        f'{key_node.start_mark.line + 1}); a parameter file sets each once', key_node.start_mark)
                seen[key] = key_node.start_mark.line
            return super().construct_mapping(node, deep)
    return Loader


def read_parameter_file(path: str | Path, strict: bool = False, names=None) -> ParameterFile:
    """Read a parameter YAML file: every schema parameter, validated, with the defaults it leaves.

    An unknown (or misspelled) name is an error naming the closest known one;
    with ``strict``, so is a schema parameter of ``names`` (default: all) that
    the file does not set.  Raises :class:`ParameterError`.
    """
    import yaml

    path = Path(path)
    try:
        doc = yaml.load(path.read_text(encoding='utf-8'), Loader=_unique_keys_loader())
    except OSError as exc:
        raise ParameterError(str(path), f'cannot read parameter file: {exc.strerror}') from None
    except UnicodeDecodeError as exc:
        raise ParameterError(str(path), f'not UTF-8 text (byte {exc.object[exc.start]:#04x} at offset '
                             f'{exc.start}); a parameter file is YAML in UTF-8') from None
    except yaml.YAMLError as exc:
        raise ParameterError(str(path), f'not valid YAML: {" ".join(str(exc).split())}') from None
    if doc is None:
        doc = {}
    if not isinstance(doc, Mapping):
        raise ParameterError(str(path), 'top level must be a mapping')
    try:
        flat = flatten_ros_yaml(doc)
        check_known(flat)
    except ParameterError as exc:
        raise ParameterError(str(path), str(exc)) from None
    values = {name: spec.default for name, spec in SPECS.items()}
    for name, value in flat.items():
        if name in SPECS:
            try:
                values[name] = validate_value(name, value)
            except ParameterError as exc:
                raise ParameterError(str(path), str(exc)) from None
    defaulted = tuple(n for n in SPECS if n not in flat)
    if strict:
        missing = [n for n in defaulted if names is None or n in names]
        if missing:
            raise ParameterError(str(path), 'not set (strict): ' + ', '.join(missing))
    return ParameterFile(path, values, defaulted)


def load_parameter_file(path: str | Path, strict: bool = False) -> dict[str, Any]:
    """The values of :func:`read_parameter_file` (every schema parameter, validated)."""
    return read_parameter_file(path, strict).values


def hybrid_from_flat(values: Mapping[str, Any], speed: float | None = None) -> HybridParameters:
    """Build :class:`HybridParameters` from flat schema values (``speed`` overrides)."""
    tire = TireParameters(**{k.split('.', 1)[1]: float(values[k]) for k in SPECS
                             if k.startswith('tire.') and k in values})
    vehicle = VehicleParameters(**{k.split('.', 1)[1]: float(values[k]) for k in SPECS
                                   if k.startswith('vehicle.') and k in values})
    v = float(values.get('speed', 0.0) if speed is None else speed)
    return HybridParameters(tire, vehicle, v / tire.a)
