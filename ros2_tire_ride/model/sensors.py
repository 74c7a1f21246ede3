"""Simulated ride sensors: body IMU, hub accelerometer, suspension-travel sensor (the observer's truth).

The virtual sensor of :mod:`~ros2_tire_ride.model.observer` estimates the
contact forces and the road from what a vehicle can carry: the body IMU's
vertical ``linear_acceleration.z`` (sensor_msgs/Imu, z up), optionally a
vertical accelerometer on the hub (knuckle) and a suspension-travel
(ride-height) sensor.  This module turns a full-rate truth stream (the
integrator's knots at ``model.integration_rate``, 2 kHz, with the outputs
``a_s``, ``hub_acc``, ``travel``) into what those sensors would deliver at
their own rate (200 Hz by default), with seeded noise.

Sensor model (one channel; every number in SI units)
-----------------------------------------------------
::

    measured_j = LSB round( ( L[ y + n ](t_j) + offset + b(t_j) + e_j ) / LSB )

* ``y``: the model output the sensor sees (``a_s``, ``hub_acc`` or ``travel``).
* ``n``: white noise of one-sided density ``density`` (SI/sqrt(Hz)) *before*
  the sensor's low-pass: a MEMS accelerometer's noise density is specified at
  the sensing element and its digital filter shapes it like the signal.
* ``L``: the sensor's anti-aliasing low-pass, modelled as a continuous-time
  second-order Butterworth with -3 dB bandwidth ``bandwidth_hz`` (default
  ``bandwidth_ratio * rate``), unit DC gain (:func:`butterworth2`).  It runs
  at the full rate (the signal through its exact frequency response,
  :func:`lowpass_series`; the noise through an exact van Loan discretization)
  and is read every ``integration_rate / rate`` knots.  The observer
  (:mod:`~ros2_tire_ride.model.observer`) models the same continuous filter as
  states, so what the sensor folds down from above its Nyquist frequency is in
  the observer's model too.
* ``offset``: the known constant the sensor adds: +9.80665 m/s^2 for the
  accelerometers (specific force along z up at rest), 0 for travel.
* ``b``: the bias: a turn-on value drawn from N(0, ``bias_sigma``^2) plus the
  bias instability as a random walk of intensity ``bias_rw`` (SI/sqrt(s):
  std ``bias_rw sqrt(t)`` after t seconds), or, with ``bias_tau``, a
  first-order Gauss-Markov process of correlation time ``bias_tau`` and
  stationary std ``bias_rw sqrt(bias_tau / 2)``.
* ``e``: white noise per sample (``sample_sigma``) and the quantization to
  ``lsb`` (variance LSB^2 / 12).

Defaults (:data:`ACCELEROMETER`, :data:`TRAVEL_SENSOR`)
-------------------------------------------------------
Accelerometers: the **Analog Devices ADXL313** (3-axis digital MEMS
accelerometer qualified for automotive use, AEC-Q100 grade ADXL313W), data
sheet Table 1 ("Specifications", TA = 25 degC, VS = 3.3 V), Z axis, the one
mounted vertical:

* noise density **250 ug/sqrt(Hz)** (Z axis; X and Y: 150 ug/sqrt(Hz), the
  figure of the issue's 2-DOF comparison: pass ``density=150e-6 * G0`` to use
  it, or mount a lateral axis vertical);
* output resolution 1024 LSB/g in full-resolution mode: LSB = 0.977 mg;
* bandwidth = ODR / 2 (its digital filter): ``bandwidth_ratio = 0.5``, i.e.
  100 Hz at 200 Hz (modelled as a 2nd-order Butterworth; the data sheet gives
  the bandwidth, not the filter's shape);
* turn-on bias: initial 0 g output, Z axis, +-75 mg typical: ``bias_sigma``
  = 75 mg (0.74 m/s^2) taken as one standard deviation;
* bias instability: the data sheet gives no Allan-variance figure, only the
  0 g offset temperature coefficient, Z axis +-0.75 mg/degC.  The default
  random walk ``bias_rw = 3.0e-4 m/s^2/sqrt(s)`` is that coefficient times a
  temperature change of 1 degC in 10 minutes (0.75 mg after 600 s:
  0.75e-3 * 9.80665 / sqrt(600) = 3.0e-4), an assumption for a sensor in a
  car body (0.16 mg std of drift over a 60 s run).  That is more than a
  typical MEMS in-run bias instability (tens of ug) and stands in for the
  temperature drift, which is what moves a car's accelerometer bias.

Suspension travel: a ride-height sensor (Hall-effect angle sensor on a
linkage): 0.1 mm per-sample noise (``sample_sigma``), its own low-pass at
``bandwidth_ratio`` of its rate, no bias (the static ride height is
calibrated out; the model's ``travel`` is the dynamic part).

Not modelled: range saturation (the ADXL313 reads +-4 g; a hub on a rough
road exceeds that, a real hub accelerometer would be a +-16 g or higher part
with a coarser LSB), scale-factor error, cross-axis sensitivity, body pitch
(gravity projection) and time-stamp jitter.
"""
from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace

import numpy as np
import scipy.fft
import scipy.linalg
import scipy.signal

__all__ = ['G0', 'SensorNoise', 'SensorChannel', 'ACCELEROMETER', 'TRAVEL_SENSOR', 'SENSOR_OUTPUTS',
           'SENSOR_OFFSETS', 'DEFAULT_RATE', 'TRUTH_OUTPUTS', 'butterworth', 'butterworth2', 'butterworth_response',
           'lowpass_series', 'van_loan', 'sensor_channels', 'Measurements', 'sample_sensors', 'RideTruth',
           'simulate_ride', 'noise_from_values', 'simulated_sensors', 'observer_sensors', 'SensorStream']

#: Standard gravity (m/s^2): what a z-up accelerometer reads at rest.
G0 = 9.80665
#: Default sensor (and observer) rate, Hz.
DEFAULT_RATE = 200.0
#: The model output each sensor sees.
SENSOR_OUTPUTS = {'body': 'a_s', 'hub': 'hub_acc', 'travel': 'travel'}
#: The known constant each sensor adds (gravity for the accelerometers, z up).
SENSOR_OFFSETS = {'body': G0, 'hub': G0, 'travel': 0.0}
#: Outputs of the truth model (integrator) needed by the sensors and the comparisons.
TRUTH_OUTPUTS = ('T_z', 'T_x', 'Z_u', 'X_u', 'Z_s', 'hub', 'a_s', 'Z_s_rate', 'hub_acc', 'travel')


@dataclass(frozen=True)
class SensorNoise:
    """Noise, bias and bandwidth of one sensor channel (module doc); SI units of its output.

    ``density``: one-sided white-noise density before the low-pass (SI/sqrt(Hz));
    ``lsb``: quantization step (0: none); ``sample_sigma``: white noise per sample;
    ``bias_sigma``: turn-on bias std; ``bias_rw``: bias instability, random-walk
    intensity (SI/sqrt(s)); ``bias_tau``: Gauss-Markov correlation time (s) or None
    for a random walk; ``bandwidth_hz``: -3 dB bandwidth of the 2nd-order
    Butterworth low-pass (``math.inf``: no filter, the output is sampled
    directly), default ``bandwidth_ratio * rate``; ``source``: where the
    figures come from.
    """

    density: float = 0.0
    lsb: float = 0.0
    sample_sigma: float = 0.0
    bias_sigma: float = 0.0
    bias_rw: float = 0.0
    bias_tau: float | None = None
    bandwidth_hz: float | None = None
    bandwidth_ratio: float = 0.5
    source: str = ''

    def __post_init__(self):
        for name in ('density', 'lsb', 'sample_sigma', 'bias_sigma', 'bias_rw', 'bandwidth_ratio'):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f'{name}: {v!r} must be a finite number >= 0')
        if self.bias_tau is not None and not (math.isfinite(self.bias_tau) and self.bias_tau > 0):
            raise ValueError(f'bias_tau: {self.bias_tau!r} must be > 0 (or None for a random walk)')
        if self.bandwidth_hz is not None and not self.bandwidth_hz > 0:
            raise ValueError(f'bandwidth_hz: {self.bandwidth_hz!r} must be > 0')

    @property
    def has_bias(self) -> bool:
        """The observer carries a bias state for this sensor."""
        return self.bias_sigma > 0 or self.bias_rw > 0

    def bandwidth(self, rate: float) -> float:
        """-3 dB bandwidth (Hz) of the low-pass at sample rate ``rate`` (inf: no filter)."""
        return float(self.bandwidth_hz) if self.bandwidth_hz is not None else self.bandwidth_ratio * float(rate)

    def filtered(self, rate: float) -> bool:
        return math.isfinite(self.bandwidth(rate)) and self.bandwidth(rate) > 0

    def sample_variance(self, rate: float) -> float:
        """Variance (SI^2) of the part of the noise that is white from sample to sample.

        Quantization LSB^2/12 plus ``sample_sigma``^2; without a low-pass the
        density is taken over the Nyquist band too (density^2 rate / 2).
        """
        v = self.lsb ** 2 / 12.0 + self.sample_sigma ** 2
        if not self.filtered(rate):
            v += self.density ** 2 * rate / 2.0
        return v

    def filtered_std(self, rate: float) -> float:
        """Std of the density noise after the low-pass (density sqrt(ENBW); ENBW = pi f_c / (2 sqrt 2))."""
        if not self.filtered(rate):
            return 0.0
        return self.density * math.sqrt(math.pi * self.bandwidth(rate) / (2.0 * math.sqrt(2.0)))

    def bias_stationary_std(self) -> float:
        """Stationary bias-instability std of the Gauss-Markov model (inf for a random walk)."""
        if self.bias_tau is None:
            return math.inf if self.bias_rw > 0 else 0.0
        return self.bias_rw * math.sqrt(self.bias_tau / 2.0)


#: Vertical MEMS accelerometer, ADXL313 Z axis (module doc for the figures and their source).
ACCELEROMETER = SensorNoise(
    density=250e-6 * G0, lsb=G0 / 1024.0, bias_sigma=75e-3 * G0, bias_rw=3.0e-4, bandwidth_ratio=0.5,
    source='Analog Devices ADXL313 data sheet, Table 1, Z axis: 250 ug/sqrt(Hz), 1024 LSB/g, '
           'BW = ODR/2, 0 g offset +-75 mg; bias random walk from 0.75 mg/degC x 1 degC / 10 min')
#: Suspension-travel (ride-height) sensor: 0.1 mm per sample, no bias.
TRAVEL_SENSOR = SensorNoise(sample_sigma=1e-4, bandwidth_ratio=0.5,
                            source='ride-height sensor, 0.1 mm per sample (assumed)')
_DEFAULT_NOISE = {'body': ACCELEROMETER, 'hub': ACCELEROMETER, 'travel': TRAVEL_SENSOR}


@dataclass(frozen=True)
class SensorChannel:
    """One sensor: ``name`` ('body', 'hub', 'travel'), the model ``output`` it sees, the known
    ``offset`` it adds and its ``noise``."""

    name: str
    output: str
    offset: float
    noise: SensorNoise


def sensor_channels(sensors: Sequence[str] = ('body',),
                    noise: Mapping[str, SensorNoise] | SensorNoise | None = None) -> tuple[SensorChannel, ...]:
    """The channels of a sensor set: names from 'body', 'hub', 'travel' (order kept).

    ``noise``: per-sensor :class:`SensorNoise` overrides (a mapping by name), one
    :class:`SensorNoise` for every accelerometer, or None for the defaults.
    """
    if isinstance(sensors, str):
        sensors = (sensors,)
    out = []
    for s in sensors:
        if s not in SENSOR_OUTPUTS:
            raise ValueError(f'sensors: {s!r} is not allowed; allowed: ' + ', '.join(SENSOR_OUTPUTS))
        if s in (c.name for c in out):
            raise ValueError(f'sensors: {s!r} given twice')
        if isinstance(noise, SensorNoise):
            nz = noise if s != 'travel' else _DEFAULT_NOISE[s]
        elif noise is not None and s in noise:
            nz = noise[s]
        else:
            nz = _DEFAULT_NOISE[s]
        out.append(SensorChannel(s, SENSOR_OUTPUTS[s], SENSOR_OFFSETS[s], nz))
    if not out:
        raise ValueError('sensors: at least one sensor is needed')
    return tuple(out)


def butterworth2(bandwidth_hz: float):
    """(A, b, c) of the unit-DC-gain 2nd-order Butterworth low-pass w_c^2 / (s^2 + sqrt2 w_c s + w_c^2).

    States [p, p'] with the output p: p'' = w_c^2 (input - p) - sqrt2 w_c p'.
    """
    return butterworth(2, bandwidth_hz)


def butterworth(order: int, bandwidth_hz: float):
    """(A, b, c) of a unit-DC-gain Butterworth low-pass of even ``order`` (-3 dB at ``bandwidth_hz``).

    Cascade of order/2 second-order sections w_c^2 / (s^2 + w_c s / Q_i + w_c^2),
    Q_i = 1 / (2 sin((2 i - 1) pi / (2 order))), each with states [p_i, p_i']
    (the highest Q first); the output is the last section's p.
    """
    order = int(order)
    if order < 2 or order % 2:
        raise ValueError(f'order: {order} must be even and >= 2')
    wc = 2.0 * math.pi * float(bandwidth_hz)
    ns = order // 2
    A = np.zeros((order, order))
    b = np.zeros(order)
    for i in range(ns):
        Q = 1.0 / (2.0 * math.sin((2 * i + 1) * math.pi / (2 * order)))
        j = 2 * i
        A[j, j + 1] = 1.0
        A[j + 1, j] = -wc * wc
        A[j + 1, j + 1] = -wc / Q
        if i == 0:
            b[j + 1] = wc * wc
        else:
            A[j + 1, j - 2] = wc * wc            # input: the previous section's output
    c = np.zeros(order)
    c[order - 2] = 1.0
    return A, b, c


def butterworth_response(order: int, bandwidth_hz: float, f_hz) -> np.ndarray:
    """Complex frequency response of :func:`butterworth` at ``f_hz``."""
    A, b, c = butterworth(order, bandwidth_hz)
    f = np.atleast_1d(np.asarray(f_hz, float))
    lam, V = np.linalg.eig(A)
    cv, vb = c @ V, np.linalg.solve(V, b)
    return ((cv * vb)[None, :] / (2j * math.pi * f[:, None] - lam[None, :])).sum(axis=1)


def lowpass_series(y: np.ndarray, h: float, bandwidth_hz: float, order: int = 2) -> np.ndarray:
    """``y`` (knots at step ``h``) through the continuous Butterworth of :func:`butterworth`, at rest on
    ``y[0]`` before the first knot.

    Applied in the frequency domain, H(j 2 pi f) on the FFT of the knots (padded
    with the first and last values): exact for a signal band-limited below the
    Nyquist frequency of the knots (the truth's content lies below v n_max, a
    fraction of it), where a hold-based discretization is not (a first-order
    hold is 0.8 % off at 100 Hz with 2 kHz knots).
    """
    y = np.asarray(y, float)
    tau = 1.0 / (2.0 * math.pi * float(bandwidth_hz) * 0.38)       # slowest decay of the Butterworths used
    pad = max(256, int(math.ceil(40.0 * tau / h)))
    x = np.concatenate([np.full(pad, y[0]), y, np.full(pad, y[-1])])
    n = scipy.fft.next_fast_len(x.size, real=True)
    X = np.fft.rfft(x, n)
    H = butterworth_response(order, bandwidth_hz, np.fft.rfftfreq(n, h))
    return np.fft.irfft(X * H, n)[pad:pad + y.size]


def van_loan(F: np.ndarray, GQG: np.ndarray, dt: float, halvings: int = 6):
    """Exact discretization (Phi, Qd) of x' = F x + w, E[w w'] = GQG delta, over ``dt``.

    Van Loan's block exponential over dt / 2^halvings (where the exponential
    of -F stays well scaled even for stiff F), then doubled back:
    Phi(2h) = Phi(h)^2, Qd(2h) = Qd(h) + Phi(h) Qd(h) Phi(h)'.
    """
    n = F.shape[0]
    h = dt / 2 ** halvings
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n] = -F
    M[:n, n:] = GQG
    M[n:, n:] = F.T
    E = scipy.linalg.expm(M * h)
    Phi = E[n:, n:].T
    Q = Phi @ E[:n, n:]
    Q = 0.5 * (Q + Q.T)
    for _ in range(halvings):
        Q = Q + Phi @ Q @ Phi.T
        Phi = Phi @ Phi
    return Phi, 0.5 * (Q + Q.T)


@dataclass
class Measurements:
    """Sampled sensor readings: ``t`` (s, the instants they represent), ``values`` (samples x
    sensors, in ``names`` order, NaN = missing), ``knots`` the full-rate knot index of each
    sample, ``bias`` the true bias (samples x sensors), ``rate`` (Hz), ``channels``."""

    t: np.ndarray
    values: np.ndarray
    names: tuple
    knots: np.ndarray
    bias: np.ndarray
    rate: float
    channels: tuple

    def column(self, name: str) -> np.ndarray:
        return self.values[:, self.names.index(name)]

    def with_gap(self, t_start: float, t_end: float, sensors: Sequence[str] | None = None) -> Measurements:
        """A copy with the samples of ``sensors`` (default all) in [t_start, t_end) set missing (NaN)."""
        v = self.values.copy()
        rows = (self.t >= t_start) & (self.t < t_end)
        cols = [self.names.index(s) for s in (sensors or self.names)]
        v[np.ix_(rows, cols)] = np.nan
        return replace(self, values=v)


def _filter_channel(y: np.ndarray, h: float, bandwidth_hz: float, density: float, rng) -> np.ndarray:
    """The low-pass output at every knot: signal y (FOH-exact) plus the filtered white noise (exact)."""
    out = lowpass_series(y, h, bandwidth_hz, 2)
    if density > 0:
        A, b, c = butterworth2(bandwidth_hz)
        q = density ** 2 / 2.0                    # two-sided intensity of a one-sided density
        Phi, Qd = van_loan(A, q * np.outer(b, b), h)
        L = np.linalg.cholesky(Qd)
        w = rng.standard_normal((y.size, 2)) @ L.T
        # the noise state starts from its stationary distribution: x_0 ~ N(0, P_inf)
        P_inf = scipy.linalg.solve_continuous_lyapunov(A, -q * np.outer(b, b))
        w[0] = np.linalg.cholesky(P_inf) @ rng.standard_normal(2)
        # x_k = Phi x_{k-1} + w_k, noise output c x_k: one lfilter per state component
        noise = np.zeros(y.size)
        for i in range(2):
            # ss2tf gives c (zI - Phi)^-1 e_i, strictly proper (a one-step delay); x_k = sum_j Phi^(k-j) w_j
            # has none: multiply by z, i.e. drop the leading zero of the numerator
            num_i, den_i = scipy.signal.ss2tf(Phi, np.eye(2), c[None, :], np.zeros((1, 2)), input=i)
            noise += scipy.signal.lfilter(np.r_[num_i[0][1:], 0.0], den_i, w[:, i])
        out = out + noise
    return out


def sample_sensors(y_full: np.ndarray, names: Sequence[str], h: float,
                   sensors: Sequence[str] = ('body',), rate: float = DEFAULT_RATE,
                   noise: Mapping[str, SensorNoise] | SensorNoise | None = None, seed=0,
                   t0: float = 0.0) -> Measurements:
    """Sensor readings at ``rate`` (Hz) from full-rate truth knots.

    ``y_full``: knots x outputs at step ``h`` (s), columns named ``names``
    (must hold the sensors' outputs); knot k is at ``t0 + k h``.  The
    sensors sample knots 0, R, 2R, ... with R = 1 / (rate h) (an integer).
    Noise from ``numpy.random.default_rng(seed)``: the same seed gives the same
    readings.  See the module doc for the sensor model.
    """
    y_full = np.asarray(y_full, float)
    names = tuple(names)
    ratio = 1.0 / (float(rate) * h)
    R = int(round(ratio))
    if R < 1 or abs(ratio - R) > 1e-6:
        raise ValueError(f'rate: {rate:g} Hz must divide the truth rate {1 / h:g} Hz')
    channels = sensor_channels(sensors, noise)
    rng = np.random.default_rng(seed)
    knots = np.arange(0, y_full.shape[0], R)
    n = knots.size
    dts = 1.0 / float(rate)
    values = np.empty((n, len(channels)))
    bias = np.zeros((n, len(channels)))
    for j, ch in enumerate(channels):
        nz = ch.noise
        y = y_full[:, names.index(ch.output)]
        if nz.filtered(rate):
            sig = _filter_channel(y, h, nz.bandwidth(rate), nz.density, rng)[knots]
        else:
            sig = y[knots] + (rng.standard_normal(n) * nz.density * math.sqrt(rate / 2.0) if nz.density else 0.0)
        b = np.zeros(n)
        if nz.bias_sigma > 0:
            b += nz.bias_sigma * rng.standard_normal()
        if nz.bias_rw > 0:
            if nz.bias_tau is None:
                steps = nz.bias_rw * math.sqrt(dts) * rng.standard_normal(n)
                steps[0] = 0.0
                b += np.cumsum(steps)
            else:
                phi = math.exp(-dts / nz.bias_tau)
                s_inf = nz.bias_stationary_std()
                e = s_inf * math.sqrt(1 - phi * phi) * rng.standard_normal(n)
                e[0] = s_inf * rng.standard_normal()
                b += scipy.signal.lfilter([1.0], [1.0, -phi], e)
        bias[:, j] = b
        m = sig + ch.offset + b
        if nz.sample_sigma > 0:
            m = m + nz.sample_sigma * rng.standard_normal(n)
        if nz.lsb > 0:
            m = nz.lsb * np.round(m / nz.lsb)
        values[:, j] = m
    return Measurements(t=t0 + knots * h, values=values, names=tuple(c.name for c in channels), knots=knots,
                        bias=bias, rate=float(rate), channels=channels)


@dataclass
class RideTruth:
    """A simulated ride: full-rate truth and sensor readings.

    ``h`` knot step (s); ``y`` knots x ``names`` (:data:`TRUTH_OUTPUTS`); ``u``
    road elevation at the knots (m); ``speed`` (m/s); ``measurements``
    (:class:`Measurements`); ``values`` the parameter values used (flat schema).
    """

    h: float
    y: np.ndarray
    names: tuple
    u: np.ndarray
    speed: float
    measurements: Measurements
    values: dict = field(repr=False, default_factory=dict)

    @property
    def t(self) -> np.ndarray:
        return np.arange(self.y.shape[0]) * self.h

    def column(self, name: str) -> np.ndarray:
        """Full-rate truth of an output; 'Z_r' is the road elevation."""
        if name == 'Z_r':
            return self.u
        return self.y[:, self.names.index(name)]


def simulate_ride(values: Mapping, speed: float | None = None, duration: float = 60.0, *, road=None,
                  sensors: Sequence[str] = ('body', 'hub', 'travel'), rate: float = DEFAULT_RATE,
                  noise: Mapping[str, SensorNoise] | SensorNoise | None = None, seed=0,
                  x0: float = 0.0) -> RideTruth:
    """Drive the hybrid model over a road with :class:`~ros2_tire_ride.model.integrator.RideIntegrator`
    and read the sensors.

    ``values``: flat parameter values (:func:`~ros2_tire_ride.model.parameters.load_parameter_file`);
    ``speed`` m/s (default ``values['speed']``); ``road``: any object with
    ``evaluate(x) -> (Z_r, dZ_r/dx)`` (default: the suite's road,
    :func:`~ros2_tire_ride.model.road_events.road_from_values`), sampled at
    ``road.sample_rate`` from distance ``x0`` (m) like the road publisher;
    the integrator runs at ``model.integration_rate`` with its outputs grouped by
    ``rate``.  ``seed`` seeds the sensor noise.
    """
    from .hybrid import HybridModel
    from .integrator import RideIntegrator
    from .parameters import hybrid_from_flat
    from .road import sample_at_speed
    from .road_events import road_from_values
    values = dict(values)
    speed = float(values['speed'] if speed is None else speed)
    model = HybridModel(hybrid_from_flat(values, speed), int(values['model.harmonics']),
                        float(values['model.max_frequency']), outputs=TRUTH_OUTPUTS)
    fs = float(values['model.integration_rate'])
    integ = RideIntegrator(model, fs, float(rate), float(values.get('model.max_gap', 1.0)))
    if road is None:
        road = road_from_values(values)
    sr = float(values.get('road.sample_rate', 1000.0))
    n = int(round(duration * sr)) + 2
    t = np.arange(n) / sr
    z, zd = sample_at_speed(road, speed, t, x0_m=x0)
    t_ns = np.round(t * 1e9).astype(np.int64)
    ys, us = [], []
    chunk = 4096
    for i in range(0, n, chunk):
        res = integ.push(t_ns[i:i + chunk], z[i:i + chunk], zd[i:i + chunk], speed, period=1.0 / sr)
        for batch in res.batches:
            ys.append(batch.y)
            us.append(batch.u)
    y = np.concatenate(ys)
    u = np.concatenate(us)
    keep = int(round(duration * fs)) + 1
    y, u = y[:keep], u[:keep]
    meas = sample_sensors(y, model.output_names, 1.0 / fs, sensors, rate, noise, seed)
    return RideTruth(h=1.0 / fs, y=y, names=model.output_names, u=u, speed=speed, measurements=meas,
                     values=values)


# ---------------------------------------------------------------------------
# From the parameter schema, and the streaming sensors of the hybrid-model node
# ---------------------------------------------------------------------------

def noise_from_values(values: Mapping) -> dict:
    """{sensor: SensorNoise} from the ``sensors.*`` parameters (defaults: :data:`ACCELEROMETER`,
    :data:`TRAVEL_SENSOR`)."""
    acc = replace(ACCELEROMETER, density=float(values['sensors.accel_density']),
                  bias_sigma=float(values['sensors.accel_bias']), bias_rw=float(values['sensors.accel_bias_walk']))
    travel = replace(TRAVEL_SENSOR, sample_sigma=float(values['sensors.travel_noise']))
    return {'body': acc, 'hub': acc, 'travel': travel}


def simulated_sensors(values: Mapping) -> tuple:
    """The sensors the hybrid-model node simulates (``sensors.imu``, ``sensors.hub``, ``sensors.travel``)."""
    return tuple(s for s, key in (('body', 'sensors.imu'), ('hub', 'sensors.hub'), ('travel', 'sensors.travel'))
                 if values[key])


def observer_sensors(values: Mapping) -> tuple:
    """The sensor set of ``observer.sensors`` ('body', 'body+hub', 'body+travel') as names."""
    return tuple(str(values['observer.sensors']).split('+'))


class SensorStream:
    """The sensors of :func:`sample_sensors`, fed the truth knots block by block as they come.

    ``push(t0_ns, y, names)`` takes consecutive knots (rows of ``y``, step
    ``h``, the first at ``t0_ns``) and returns the readings completed by them:
    a list of ``(t_ns, values)`` with one value per channel (``names``
    order).  A reading is taken at every knot whose stamp is a multiple of
    1 / ``rate`` (so every node on one clock samples the same instants).

    Same sensor model as :func:`sample_sensors`, in streaming form:

    * the low-pass acts on the knots as the band-limited continuous filter
      does (the convolution with its impulse response sampled at ``h`` through
      the frequency response, as :func:`lowpass_series`), causal part and
      :attr:`delay` knots of the acausal ripple, so a reading is returned
      ``delay`` knots after its instant;
    * the density noise through the same filter is its exact discretization
      from reading to reading (:func:`van_loan` over 1 / ``rate``), the bias a
      turn-on value plus the random walk, then the per-sample noise and the
      quantization.

    Noise from ``numpy.random.default_rng(seed)``, drawn reading by reading
    (the offline :func:`sample_sensors` draws in another order: the same
    statistics, not the same numbers).  A gap (knots not continuing the last
    stamp) restarts the filters on the new first knot.
    """

    TAIL = 40.0                 # filter memory: this many slowest time constants of the Butterworth

    def __init__(self, sensors: Sequence[str], h: float, rate: float = DEFAULT_RATE,
                 noise: Mapping[str, SensorNoise] | SensorNoise | None = None, seed=0, delay: int = 16):
        self.channels = sensor_channels(sensors, noise)
        self.names = tuple(c.name for c in self.channels)
        self.h, self.rate = float(h), float(rate)
        self.period_ns = round(1e9 / self.rate)
        self.h_ns = round(self.h * 1e9)
        if self.period_ns % self.h_ns:
            raise ValueError(f'sensors.rate: {rate:g} Hz must divide the integration rate {1 / h:g} Hz')
        self.delay = int(delay)
        self.rng = np.random.default_rng(seed)
        self._taps = []
        self._noise = []
        for ch in self.channels:
            nz = ch.noise
            if nz.filtered(rate):
                bw = nz.bandwidth(rate)
                tau = 1.0 / (2.0 * math.pi * bw * 0.38)
                n = int(math.ceil(self.TAIL * tau / self.h))
                N = scipy.fft.next_fast_len(4 * (n + self.delay), real=True)
                g = np.fft.irfft(butterworth_response(2, bw, np.fft.rfftfreq(N, self.h)), N)
                # taps g[-delay .. n-1]: y_f[k] = sum_m g[m] y[k - m]
                self._taps.append(np.concatenate([g[N - self.delay:], g[:n]])[::-1].copy())
                A, b, c = butterworth2(bw)
                q = nz.density ** 2 / 2.0
                Phi, Qd = van_loan(A, q * np.outer(b, b), 1.0 / self.rate)
                P_inf = scipy.linalg.solve_continuous_lyapunov(A, -q * np.outer(b, b))
                self._noise.append((Phi, np.linalg.cholesky(Qd + 1e-300 * np.eye(2)) if q else None, c,
                                    np.linalg.cholesky(P_inf + 1e-300 * np.eye(2)) if q else None))
            else:
                self._taps.append(None)
                self._noise.append(None)
        self._hist = max((t.size for t in self._taps if t is not None), default=1)   # knots the filters read
        self._plan = [self._channel_plan(j) for j in range(len(self.channels))]
        # normal draws per reading, in the order _read takes them (the first reading has no bias step)
        self._draws = [sum(p[-1][k] for p in self._plan) for k in (0, 1)]
        self._reset_run()

    def _channel_plan(self, j: int) -> tuple:
        """The constants of channel ``j``'s reading as Python floats (a reading is a few dozen flops: numpy
        calls on 2-vectors cost more than the arithmetic), and its normal draws (first reading, later ones)."""
        ch, taps = self.channels[j], self._taps[j]
        nz = ch.noise
        white = nz.density * math.sqrt(self.rate / 2.0) if taps is None and nz.density else 0.0
        noise = None
        if taps is not None and self._noise[j][1] is not None:
            Phi, L, c, L_inf = self._noise[j]
            noise = tuple(float(x) for x in (*Phi.ravel(), *L.ravel(), *c, *L_inf.ravel()))
        if nz.bias_rw > 0:
            bias = (1.0, nz.bias_rw * math.sqrt(1.0 / self.rate)) if nz.bias_tau is None else \
                (math.exp(-1.0 / (self.rate * nz.bias_tau)),
                 nz.bias_stationary_std() * math.sqrt(1 - math.exp(-1.0 / (self.rate * nz.bias_tau)) ** 2))
        else:
            bias = None
        n_noise = (1 if white else 0) + (2 if noise is not None else 0) + (1 if nz.sample_sigma > 0 else 0)
        return (taps, white, noise, bias, float(ch.offset), float(nz.sample_sigma), float(nz.lsb),
                (n_noise, n_noise + (1 if bias is not None else 0)))

    def _reset_run(self):
        self._buf = None           # knots kept for the filters (rows 0 .. _len-1), the first at self._buf_t0
        self._len = 0
        self._next_ns = None       # stamp of the next knot expected
        self._xn = [None] * len(self.channels)     # filtered-noise states
        self._bias = np.array([c.noise.bias_sigma * self.rng.standard_normal() if c.noise.bias_sigma else 0.0
                               for c in self.channels])
        self._first_reading = True

    def _columns(self, names) -> list:
        names = tuple(names)
        if names != self._names_seen:
            self._names_seen, self._cols = names, [names.index(c.output) for c in self.channels]
        return self._cols

    _names_seen = None

    def _append(self, cols: np.ndarray) -> None:
        """Knots onto the filters' buffer (a row per channel, a column per knot, so that a filter reads one
        contiguous run; kept at least the filters' memory back: when it is full, the newest knots move to its
        front)."""
        n = cols.shape[0]
        if self._len + n > self._buf.shape[1]:
            keep = min(self._len, self._hist + self.delay + 1)
            cut = self._len - keep
            buf = self._buf if keep + n <= self._buf.shape[1] else np.empty((cols.shape[1], keep + n + 4096))
            buf[:, :keep] = self._buf[:, cut:self._len]             # (numpy copies an overlap safely)
            self._buf, self._len = buf, keep
            self._buf_t0 += cut * self.h_ns
        self._buf[:, self._len:self._len + n] = cols.T
        self._len += n

    def push(self, t0_ns: int, y: np.ndarray, names: Sequence[str]) -> list:
        """The readings completed by the knots ``y`` from ``t0_ns``: a list of ``(t_ns, values)``."""
        stamps, values = self.push_arrays(t0_ns, y, names)
        return list(zip(stamps.tolist(), values))

    def push_arrays(self, t0_ns: int, y: np.ndarray, names: Sequence[str]) -> tuple:
        """:meth:`push` as (stamps in ns, int64; values, a row per reading)."""
        cols = np.asarray(y, float)[:, self._columns(names)]
        if self._next_ns is not None and t0_ns != self._next_ns:
            self._reset_run()
        if self._buf is None:
            pad = self._hist
            self._buf = np.empty((cols.shape[1], pad + 4096 + cols.shape[0]))
            self._buf[:, :pad] = cols[0][:, None]                   # at rest on the first knot
            self._len = pad
            self._buf_t0 = t0_ns - pad * self.h_ns
            self._started = t0_ns
        self._append(cols)
        self._next_ns = t0_ns + cols.shape[0] * self.h_ns
        last_ready = self._next_ns - (1 + self.delay) * self.h_ns     # the newest knot with its delay in hand
        first = max(self._started, self._buf_t0 + (self._hist - self.delay) * self.h_ns)
        t = -(-first // self.period_ns) * self.period_ns
        stamps = np.arange(t, last_ready + 1, self.period_ns, dtype=np.int64)
        if not stamps.size:
            return stamps, np.empty((0, len(self.channels)))
        rows = [self._read(int(stamps[0]))[None, :]] if self._first_reading else []
        if stamps.size > len(rows):
            rows.append(self._read_many(stamps[len(rows):]))
        self._started = int(stamps[-1]) + 1
        return stamps, rows[0] if len(rows) == 1 else np.concatenate(rows)

    def _read_many(self, stamps: np.ndarray) -> np.ndarray:
        """The readings at ``stamps`` (after the first reading of a run), a row each: what :meth:`_read` gives
        one by one, the normal draws of all of them in one call (the same sequence), the filters a row of
        products summed per reading (so a reading does not depend on how many are read together)."""
        k = stamps.size
        i = (stamps - self._buf_t0) // self.h_ns           # columns of the knots at the stamps
        draws = self.rng.standard_normal(k * self._draws[1]).reshape(k, self._draws[1])
        vals = np.empty((k, len(self.channels)))
        d = 0
        for j, (taps, white, noise, bias, offset, sample_sigma, lsb, _) in enumerate(self._plan):
            if taps is None:
                sig = self._buf[j, i]
                if white:
                    sig = sig + draws[:, d] * white
                    d += 1
            else:
                first = i + self.delay + 1 - taps.size            # the windows' first knots
                if k == 1:                  # (the node's reading a block: the window as a view, the same sums)
                    sig = np.einsum('j,j->', self._buf[j, first[0]:first[0] + taps.size], taps)[None]
                else:                       # (the readings are a period apart: every step-th window, a view)
                    step = int(first[1] - first[0])
                    win = np.lib.stride_tricks.sliding_window_view(self._buf[j, :self._len], taps.size)
                    sig = np.einsum('ij,j->i', win[first[0]:first[0] + step * k:step], taps)
                if noise is not None:
                    p00, p01, p10, p11, l00, l01, l10, l11, c0, c1, *_ = noise
                    # the state's recurrence one reading at a time, its input and output as arrays (the same
                    # operations on the same operands, so the same bits as _read)
                    u0 = (l00 * draws[:, d] + l01 * draws[:, d + 1]).tolist()
                    u1 = (l10 * draws[:, d] + l11 * draws[:, d + 1]).tolist()
                    x0, x1 = self._xn[j]
                    s0, s1 = [], []
                    for w0, w1 in zip(u0, u1):
                        x0, x1 = p00 * x0 + p01 * x1 + w0, p10 * x0 + p11 * x1 + w1
                        s0.append(x0)
                        s1.append(x1)
                    self._xn[j] = (x0, x1)
                    d += 2
                    sig = sig + (c0 * np.array(s0) + c1 * np.array(s1))
            if bias is not None:
                # b_n = rho b_(n-1) + sigma e_n, as _read computes it (0.25 us a reading)
                b, walk = float(self._bias[j]), np.empty(k)
                for r, e in enumerate(draws[:, d].tolist()):
                    walk[r] = b = bias[0] * b + bias[1] * e
                self._bias[j] = b
                d += 1
                m = sig + offset + walk
            else:
                m = sig + offset + self._bias[j]
            if sample_sigma > 0:
                m = m + sample_sigma * draws[:, d]
                d += 1
            if lsb > 0:
                m = lsb * np.round(m / lsb)
            vals[:, j] = m
        return vals

    def _read(self, t_ns: int) -> np.ndarray:
        """The reading at ``t_ns``: per channel the filtered truth, its filtered noise (the 2-state
        discretization), the bias step, the white noise per sample and the quantization, the normal draws
        in that order (:attr:`_draws` of them, in one call)."""
        i = (t_ns - self._buf_t0) // self.h_ns            # column of the knot at t
        vals = np.empty(len(self.channels))
        first = self._first_reading
        self._first_reading = False
        draws = self.rng.standard_normal(self._draws[0 if first else 1]).tolist()
        d = 0
        for j, (taps, white, noise, bias, offset, sample_sigma, lsb, _) in enumerate(self._plan):
            if taps is None:
                sig = float(self._buf[j, i])
                if white:
                    sig += draws[d] * white
                    d += 1
            else:
                sig = float(np.einsum('j,j->', self._buf[j, i + self.delay + 1 - taps.size:i + self.delay + 1], taps))
                if noise is not None:
                    p00, p01, p10, p11, l00, l01, l10, l11, c0, c1, i00, i01, i10, i11 = noise
                    e0, e1 = draws[d], draws[d + 1]
                    d += 2
                    xn = self._xn[j]
                    if xn is None:
                        x0, x1 = i00 * e0 + i01 * e1, i10 * e0 + i11 * e1
                    else:
                        x0 = p00 * xn[0] + p01 * xn[1] + (l00 * e0 + l01 * e1)
                        x1 = p10 * xn[0] + p11 * xn[1] + (l10 * e0 + l11 * e1)
                    self._xn[j] = (x0, x1)
                    sig += c0 * x0 + c1 * x1
            if bias is not None and not first:
                self._bias[j] = bias[0] * self._bias[j] + bias[1] * draws[d]
                d += 1
            m = sig + offset + self._bias[j]
            if sample_sigma > 0:
                m += sample_sigma * draws[d]
                d += 1
            if lsb > 0:
                m = lsb * round(m / lsb)
            vals[j] = m
        return vals

    def variance(self) -> np.ndarray:
        """Per-channel variance of one reading's white and filtered noise (for the messages' covariance)."""
        return np.array([c.noise.sample_variance(self.rate) + c.noise.filtered_std(self.rate) ** 2
                         for c in self.channels])
