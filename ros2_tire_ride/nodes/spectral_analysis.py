"""spectral_analysis_node: rolling mean squares and spectra of the ride signals, beside the prediction.

Subscribes ``ride/state`` and keeps, for T_z, T_x, Z_u (tire deflection),
X_u, Z_s and a_s, the mean square over a sliding window of
``spectral.window`` seconds (O(1) per sample) or exponentially weighted with
that time constant (``spectral.averaging``).  Publishes at
``spectral.report_rate`` a ``ride/statistics`` RideStatistics with the
measured mean squares, RMS and the frequency-domain prediction for the speed
in the messages and the node's tire/vehicle/road parameters (the same YAML as
the other nodes), band-limited to what the simulated signals contain
(:func:`ros2_tire_ride.model.statistics.prediction_band_hz`).  At
``spectral.spectrum_rate`` it publishes one ``ride/spectrum`` Spectrum per
signal (Welch, ``spectral.segment_length`` samples), and with each report a
``ride/comfort`` RideComfort: ISO 2631-1 Wk-weighted a_s (a_w over the
window beside its frequency-domain prediction, running RMS, MTVV, VDV, crest
factor, the basic-method flags and the Annex C comfort reactions).

Messages with non-finite values are dropped and counted; a stamp that goes
back by more than ``model.max_gap`` (a looping bag) clears the statistics,
smaller backwards stamps are dropped and counted.
"""
from __future__ import annotations

import concurrent.futures
import math

import numpy as np
from rclpy.node import Node

from ros2_tire_ride_msgs.msg import RideComfort, RideState, RideStatistics, Spectrum

from ..model import comfort
from ..model.parameters import ParameterError, hybrid_from_flat
from ..model.statistics import (SIGNAL_UNITS, SIGNALS, ExponentialMeanSquare, SlidingMeanSquare,
                                welch_psd)
from ..model.statistics import ride_prediction as prediction
from .common import (COMFORT_TOPIC, REPORT_QOS, SPECTRUM_TOPIC, STATE_TOPIC, STATS_TOPIC, STREAM_QOS,
                     InputDiagnostics, SchemaParameters, run_node, stamp_to_sec)

SPECTRAL_PARAMS = ('spectral.window', 'spectral.averaging', 'spectral.report_rate', 'spectral.spectrum_rate',
                   'spectral.segment_length', 'road.model', 'road.n_min', 'road.n_max',
                   'tire.a', 'tire.b', 'tire.h', 'tire.rho', 'tire.E', 'tire.p', 'tire.eta',
                   'vehicle.m_s', 'vehicle.m_w', 'vehicle.k', 'vehicle.c', 'model.harmonics',
                   'model.max_frequency', 'model.integration_rate', 'model.publish_rate',
                   'model.speed_tolerance', 'model.max_gap')
FIELDS = {'T_z': 't_z', 'T_x': 't_x', 'Z_u': 'tire_deflection', 'X_u': 'x_u', 'Z_s': 'z_s', 'a_s': 'a_s'}
# model output names of the hybrid model for each analysed signal
from ..model.statistics import COMFORT_WEIGHTING as WEIGHTING  # noqa: E402


class SpectralAnalysisNode(Node):
    """Rolling statistics of ride/state, published beside the model's prediction."""

    def __init__(self):
        super().__init__('spectral_analysis_node')
        self.stats = None
        self.params = SchemaParameters(self, SPECTRAL_PARAMS, self._check, self._apply)
        self.counters = {'received': 0, 'dropped_nonfinite': 0, 'dropped_backwards': 0, 'resets': 0}
        self._pool = concurrent.futures.ThreadPoolExecutor(max_workers=1)
        self._pending = None
        self._pred_speed = None
        self._pred = None              # (band, dict)
        self._dirty = True
        self._speed = None
        self._t_last = None
        self._configure(self.params.values)
        self.pub_stats = self.create_publisher(RideStatistics, STATS_TOPIC, REPORT_QOS)
        self.pub_spec = self.create_publisher(Spectrum, SPECTRUM_TOPIC, REPORT_QOS)
        self.pub_comfort = self.create_publisher(RideComfort, COMFORT_TOPIC, REPORT_QOS)
        self.diagnostics = InputDiagnostics(self, 'ride/state input', 'spectral_analysis',
                                            ('dropped_nonfinite', 'dropped_backwards', 'resets'))
        self.sub = self.create_subscription(RideState, STATE_TOPIC, self._on_state, STREAM_QOS)
        self._timers = []
        self._make_timers()

    # ---- configuration
    def _check(self, values):
        hybrid_from_flat(values, speed=0.0)
        if float(values['road.n_min']) >= float(values['road.n_max']):
            raise ParameterError('road.n_min', f'{values["road.n_min"]:g} must be below road.n_max = '
                                 f'{values["road.n_max"]:g} cycle/m')
        n = round(float(values['spectral.window']) * float(values['model.publish_rate']))
        if n < 2:
            raise ParameterError('spectral.window', f'{values["spectral.window"]:g} s holds fewer than 2 '
                                 f'samples at model.publish_rate = {values["model.publish_rate"]:g} Hz')

    def _configure(self, values):
        self.fs = float(values['model.publish_rate'])
        self.window = float(values['spectral.window'])
        self.averaging = values['spectral.averaging']
        n = int(round(self.window * self.fs))
        if self.averaging == 'sliding':
            self.stats = SlidingMeanSquare(n, len(SIGNALS))
        else:
            self.stats = ExponentialMeanSquare(self.window, 1.0 / self.fs, len(SIGNALS))
        self._raw = np.zeros((n, len(SIGNALS)))
        self._raw_pos = 0
        self._raw_count = 0
        self._reset_comfort()

    def _reset_comfort(self):
        # a_s is weighted in blocks at each report (same result as sample by sample)
        self.weighting = comfort.WeightingFilter(WEIGHTING, self.fs)
        self.comfort = comfort.ComfortAccumulator(self.fs, tau=1.0)
        self.aw_window = SlidingMeanSquare(max(int(round(self.window * self.fs)), 1), 1)
        self._a_s_pending = []

    def _make_timers(self):
        for t in self._timers:
            self.destroy_timer(t)
        v = self.params.values
        self._timers = [self.create_timer(1.0 / float(v['spectral.report_rate']), self._report),
                        self.create_timer(1.0 / float(v['spectral.spectrum_rate']), self._spectra),
                        self.create_timer(1.0, self._diagnostics)]

    def _apply(self, values, changed):
        if changed & {'spectral.window', 'spectral.averaging', 'model.publish_rate'}:
            self._configure(values)
        if changed & {'spectral.report_rate', 'spectral.spectrum_rate'}:
            self._make_timers()
        if changed - {'spectral.window', 'spectral.averaging', 'spectral.report_rate',
                      'spectral.spectrum_rate', 'spectral.segment_length'}:
            self._dirty = True

    # ---- prediction off the hot path
    def _update_prediction(self):
        if self._pending is not None:
            fut, speed = self._pending
            if fut.done():
                self._pending = None
                try:
                    self._pred = fut.result()
                    self._pred_speed = speed
                except (ParameterError, ValueError) as exc:
                    self.get_logger().error(f'prediction for {speed:g} m/s failed: {exc}')
                    self._pred, self._pred_speed = None, speed
        if self._pending is None and self._speed is not None:
            tol = float(self.params.values['model.speed_tolerance'])
            if self._dirty or self._pred_speed is None or abs(self._speed - self._pred_speed) > tol:
                self._dirty = False
                self._pending = (self._pool.submit(prediction, dict(self.params.values), self._speed), self._speed)

    # ---- samples
    def _on_state(self, msg: RideState):
        c = self.counters
        y = np.array([getattr(msg, FIELDS[s]) for s in SIGNALS])
        t = stamp_to_sec(msg.header.stamp)
        if not (np.all(np.isfinite(y)) and math.isfinite(msg.speed)):
            c['dropped_nonfinite'] += 1
            return
        if self._t_last is not None and t <= self._t_last:
            if t < self._t_last - float(self.params.values['model.max_gap']):
                c['resets'] += 1
                self.stats.reset()
                self._raw_count = self._raw_pos = 0
                self._reset_comfort()
            else:
                c['dropped_backwards'] += 1
                return
        self._t_last = t
        c['received'] += 1
        self._speed = msg.speed
        self.stats.update(y)
        self._a_s_pending.append(y[-1])
        self._raw[self._raw_pos] = y
        self._raw_pos = (self._raw_pos + 1) % self._raw.shape[0]
        self._raw_count = min(self._raw_count + 1, self._raw.shape[0])

    def window_samples(self) -> np.ndarray:
        """Raw samples in the window, oldest first."""
        if self._raw_count < self._raw.shape[0]:
            return self._raw[:self._raw_count]
        return np.roll(self._raw, -self._raw_pos, axis=0)

    # ---- reports
    def _report(self):
        self._update_prediction()
        if self._raw_count == 0:
            return
        msg = RideStatistics()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.window_length = self.window
        msg.sample_count = int(self.stats.count if self.averaging == 'sliding' else self._raw_count)
        msg.averaging = self.averaging
        msg.signal_names = list(SIGNALS)
        msg.units = [SIGNAL_UNITS[s] for s in SIGNALS]
        ms = self.stats.mean_square
        msg.mean_squares = [float(x) for x in ms]
        msg.rms = [float(math.sqrt(max(x, 0.0))) for x in ms]
        if self._pred is not None:
            band, pred = self._pred
            msg.predicted_mean_squares = [pred[s] for s in SIGNALS]
            msg.band_min_hz, msg.band_max_hz = float(band[0]), float(band[1])
            msg.speed = float(self._pred_speed)
        else:
            msg.predicted_mean_squares = [math.nan] * len(SIGNALS)
            msg.band_min_hz = msg.band_max_hz = math.nan
            msg.speed = float(self._speed if self._speed is not None else math.nan)
        self.pub_stats.publish(msg)
        self._report_comfort(msg.header.stamp)

    def _report_comfort(self, stamp):
        if self._a_s_pending:
            aw = self.weighting.process(np.asarray(self._a_s_pending))
            self._a_s_pending = []
            self.comfort.update(aw)
            for x in aw:
                self.aw_window.update(np.array([x]))
        if self.comfort.samples == 0:
            return
        r = self.comfort.result()
        m = RideComfort()
        m.header.stamp = stamp
        m.weighting = WEIGHTING
        m.a_w = float(math.sqrt(self.aw_window.mean_square[0]))
        m.a_w_predicted = float(self._pred[1]['a_w']) if self._pred is not None else math.nan
        m.running_rms = float(self.comfort.current_running_rms)
        m.mtvv, m.vdv, m.crest_factor, m.duration = float(r.mtvv), float(r.vdv), float(r.crest_factor), float(r.duration)
        m.crest_factor_exceeded = bool(r.crest_factor_exceeded)
        m.mtvv_ratio_exceeded = bool(r.mtvv_ratio_exceeded)
        m.vdv_ratio_exceeded = bool(r.vdv_ratio_exceeded)
        m.comfort_reactions = list(comfort.comfort_reaction(m.a_w))
        self.pub_comfort.publish(m)

    def _spectra(self):
        data = self.window_samples()
        seg = int(self.params.values['spectral.segment_length'])
        if data.shape[0] < min(seg, 16):
            return
        stamp = self.get_clock().now().to_msg()
        for j, name in enumerate(SIGNALS):
            f, p, n_avg = welch_psd(data[:, j], self.fs, seg)
            s = Spectrum()
            s.header.stamp = stamp
            s.signal, s.unit = name, SIGNAL_UNITS[name]
            s.frequency, s.psd = f.tolist(), p.tolist()
            s.segment_length, s.averages, s.sample_rate = int(min(seg, data.shape[0])), int(n_avg), self.fs
            self.pub_spec.publish(s)

    def _diagnostics(self):
        self.diagnostics.publish(self.counters)

    def destroy_node(self):
        if getattr(self, '_pool', None) is not None:
            self._pool.shutdown(wait=False, cancel_futures=True)
        return super().destroy_node()


def main(args=None):
    return run_node(SpectralAnalysisNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
