"""Rolling statistics of ride signals: mean squares (E(y^2) of Table 6.2, measured) and Welch PSDs.

The spectral-analysis node and ``tire-ride bag analyze`` both use these, so a
recorded run analysed offline gives the node's numbers.

* :class:`SlidingMeanSquare`: mean of y^2 over the last N samples, O(1) work
  per sample (ring buffer and running sum; the sum is recomputed exactly each
  time the buffer wraps, so rounding cannot accumulate).
* :class:`ExponentialMeanSquare`: m <- m + alpha (y^2 - m), alpha = 1 - e^{-dt/tau}.
* :func:`welch_psd`: one-sided PSD (unit^2/Hz), Hann window, 50 % overlap.
* :func:`predicted_mean_squares`: the frequency-domain E(y^2) for the band the
  simulated, sampled signals contain (see its docstring).
* :func:`predicted_a_w`: the frequency-domain ISO 2631-1 weighted r.m.s. a_w
  (the same band), :func:`weighted_prediction_psd` its integrand.
* :func:`relative_std_of_mean_square`: the statistical error of a measured mean
  square, for tolerances.
"""
from __future__ import annotations

import math

import numpy as np
import scipy.signal

__all__ = ['SlidingMeanSquare', 'ExponentialMeanSquare', 'welch_psd', 'predicted_mean_squares',
           'relative_std_of_mean_square', 'SIGNALS', 'SIGNAL_UNITS', 'prediction_band_hz', 'ride_prediction',
           'COMFORT_WEIGHTING', 'weighted_frf', 'predicted_a_w', 'weighted_prediction_psd', 'MIN_PREDICTION_SPEED']

#: Signals analysed (thesis ch. 6 names) and their units.
SIGNALS = ('T_z', 'T_x', 'Z_u', 'X_u', 'Z_s', 'a_s')
SIGNAL_UNITS = {'T_z': 'N', 'T_x': 'N', 'Z_u': 'm', 'X_u': 'm', 'Z_s': 'm', 'a_s': 'm/s^2'}
#: ISO 2631-1 weighting of the body acceleration (seated, vertical).
COMFORT_WEIGHTING = 'Wk'


class SlidingMeanSquare:
    """Mean square of the last ``n`` samples of several signals (columns)."""

    def __init__(self, n: int, n_signals: int):
        if n < 1:
            raise ValueError('window must hold at least one sample')
        self.n = int(n)
        self.buf = np.zeros((self.n, n_signals))
        self.sum = np.zeros(n_signals)
        self.count = 0
        self.pos = 0

    def update(self, y: np.ndarray) -> None:
        """Add one sample (vector of signals)."""
        sq = np.square(y)
        self.sum += sq - self.buf[self.pos]
        self.buf[self.pos] = sq
        self.pos += 1
        if self.pos == self.n:
            self.pos = 0
            self.sum = self.buf.sum(axis=0)      # exact again once per window
        self.count = min(self.count + 1, self.n)

    def update_many(self, Y: np.ndarray) -> None:
        for row in np.atleast_2d(Y):
            self.update(row)

    @property
    def mean_square(self) -> np.ndarray:
        return self.sum / max(self.count, 1)

    def samples(self) -> np.ndarray:
        """The squared samples in the window, oldest first."""
        if self.count < self.n:
            return self.buf[:self.count]
        return np.roll(self.buf, -self.pos, axis=0)

    def reset(self):
        self.buf[:] = 0
        self.sum[:] = 0
        self.count = self.pos = 0


class ExponentialMeanSquare:
    """Exponentially weighted mean square with time constant ``tau`` (s) at step ``dt`` (s)."""

    def __init__(self, tau: float, dt: float, n_signals: int):
        self.alpha = 1.0 - math.exp(-dt / tau)
        self.tau = tau
        self.value = np.zeros(n_signals)
        self.count = 0

    def update(self, y: np.ndarray) -> None:
        if self.count == 0:
            self.value = np.square(y).astype(float)
        else:
            self.value += self.alpha * (np.square(y) - self.value)
        self.count += 1

    @property
    def mean_square(self) -> np.ndarray:
        return self.value

    def reset(self):
        self.value[:] = 0
        self.count = 0


def welch_psd(y: np.ndarray, fs: float, segment_length: int):
    """One-sided Welch PSD of ``y`` (unit^2/Hz) with Hann windows, 50 % overlap.

    Returns (frequency Hz, psd, number of averaged segments).
    """
    y = np.asarray(y, float)
    nper = int(min(segment_length, y.size))
    f, p = scipy.signal.welch(y, fs=fs, window='hann', nperseg=nper, noverlap=nper // 2,
                              detrend=False, scaling='density')
    n_avg = 1 + (y.size - nper) // (nper - nper // 2) if y.size >= nper else 0
    return f, p, n_avg


def prediction_band_hz(speed: float, n_min: float, n_max: float, sample_rate: float):
    """Band (Hz) the simulated, sampled signals contain: [v n_min, min(v n_max, fs/2)].

    The synthesized road has no power outside [n_min, n_max] cycle/m, i.e.
    outside [v n_min, v n_max] Hz in time; the model integrated at ``fs``
    (the integration rate) represents nothing above fs/2; ``ride/state``
    carries every integration knot.
    """
    return speed * n_min, min(speed * n_max, 0.5 * sample_rate)


def predicted_mean_squares(frf, road, speed: float, band_hz, poles=None, rtol: float = 1e-6) -> dict:
    """E(y^2) = int |H|^2 G_r d omega over ``band_hz`` (one-sided road PSD, physical convention)."""
    from .response import mean_squares
    return mean_squares(frf, speed, road=road, convention='physical', f_min_hz=band_hz[0],
                        f_max_hz=band_hz[1], poles=poles, rtol=rtol)


def relative_std_of_mean_square(psd: np.ndarray, df: float, duration: float) -> float:
    """Relative standard deviation of a mean square measured over ``duration`` T (s).

    For a zero-mean stationary Gaussian signal with one-sided PSD G(f) (given
    on a grid of spacing ``df`` Hz), the time average of y^2 over T has
    variance (2/T) int R(tau)^2 dtau = (1/T) int_0^inf G(f)^2 df, hence
    sigma / E(y^2) = 1 / sqrt(B_e T) with the statistical bandwidth
    B_e = (int G df)^2 / int G^2 df (Bendat & Piersol, Random Data, 4th ed.,
    sec. 8.2).  A random-phase road (fixed harmonic amplitudes) is less
    variable than a Gaussian one, so this bound is conservative for it.
    """
    psd = np.asarray(psd, float)
    be = (psd.sum() * df) ** 2 / max((psd ** 2).sum() * df, 1e-300)
    return 1.0 / math.sqrt(max(be * duration, 1e-300))


#: m/s: the slowest speed :func:`ride_prediction` computes (below it the spectral integration takes minutes:
#: 43 s at 1e-6 m/s); walking pace is 1.4 m/s
MIN_PREDICTION_SPEED = 0.1


def ride_prediction(values: dict, speed: float):
    """(band_hz, {signal: predicted mean square, 'a_w': predicted Wk RMS}) for schema ``values`` at ``speed``.

    What the spectral-analysis node (and ``tire-ride bag analyze``) reports beside its
    measurements of ``ride/state`` (the integration-rate samples).  Uses the truncated
    modal model's FRF, the one the hybrid-model node integrates, over
    :func:`prediction_band_hz`; a_w (ISO 2631-1 Wk, m/s^2) over the same band.
    """
    from .hybrid import HybridModel
    from .road import road_psd_from_model
    if 0 < speed < MIN_PREDICTION_SPEED:
        raise ValueError(f'speed: {speed!r} m/s is below the {MIN_PREDICTION_SPEED:g} m/s a ride prediction is '
                         'computed from (0: standing still; the band v n_min .. v n_max shrinks to nothing and the '
                         'road PSD G_d(n)/v grows without bound as v -> 0)')
    model = HybridModel.from_values(values, speed)
    band = prediction_band_hz(speed, float(values['road.n_min']), float(values['road.n_max']),
                              float(values['model.integration_rate']))
    if speed <= 0 or band[1] <= band[0]:
        return band, {**{s: 0.0 for s in SIGNALS}, 'a_w': 0.0}
    poles = model.modal.lam
    poles = poles[np.abs(poles.imag) > 0]
    road = road_psd_from_model(values['road.model'])
    ms = predicted_mean_squares(model.modal.frf, road, speed, band, poles=poles)
    out = {s: float(ms[s]) for s in SIGNALS}
    out['a_w'] = predicted_a_w(model.modal, road, speed, band)
    return band, out


def weighted_frf(modal, name: str = COMFORT_WEIGHTING):
    """FRF Z_r -> a_w (frequency-weighted a_s, ISO 2631-1 ``name``) of a ModalModel, as {'a_w': ...}."""
    from .comfort import weight_frf

    def frf(omega):
        return {'a_w': weight_frf(np.asarray(omega) / (2 * math.pi), modal.frf(omega)['a_s'], name)}
    return frf


def predicted_a_w(modal, road_psd, speed_m_s: float, band_hz, name: str = COMFORT_WEIGHTING) -> float:
    """Frequency-domain weighted r.m.s. of the body acceleration on a random road, m/s^2.

    ``a_w^2 = int_band |W(f)|^2 |H_as(f)|^2 G_r(f) df`` with the modal FRF
    ``modal.frf`` (a ModalModel: what the time integration realises), the
    analog weighting ``name`` (ISO 2631-1 Annex A) and the one-sided temporal
    road PSD ``G_r(f) = G_d(f/v)/v`` (:class:`~ros2_tire_ride.model.road.RoadPSD`)
    over ``band_hz`` (see :func:`prediction_band_hz`);
    adaptive quadrature with the model poles as breakpoints.
    """
    poles = modal.lam[modal.lam.imag > 0]
    ms = predicted_mean_squares(weighted_frf(modal, name), road_psd, speed_m_s, band_hz, poles=poles)
    return math.sqrt(ms['a_w'])


def weighted_prediction_psd(modal, road_psd, speed_m_s: float, band_hz, df_hz: float = 0.01,
                            name: str = COMFORT_WEIGHTING):
    """(f Hz, one-sided weighted a_s PSD (m/s^2)^2/Hz) on a uniform grid over ``band_hz``."""
    f = np.arange(band_hz[0], band_hz[1], df_hz) + 0.5 * df_hz
    f = f[f < band_hz[1]]
    h = weighted_frf(modal, name)(2 * math.pi * f)['a_w']
    return f, np.abs(h) ** 2 * road_psd.temporal_hz(f, speed_m_s)
