"""spectral_analysis_node: rolling mean squares, spectra and comfort of the ride stream, beside the prediction.

Subscribes ``ride/state`` (RideState blocks of the integration-rate samples)
and runs a :class:`~ros2_tire_ride.model.analyzer.RideAnalyzer`, the same
one ``tire-ride bag analyze`` runs offline.  At every multiple t of
1 / ``spectral.report_rate`` of the stream's time, once every sample up to t
has arrived, it publishes ``ride/statistics`` (RideStatistics over the
samples stamped in (t - ``spectral.window``, t]: mean squares, RMS, the
samples lost or bridged among them, the frequency-domain prediction for the
speed the model used and the node's tire/vehicle/road parameters, over the
band the signals contain) and ``ride/comfort`` (RideComfort: ISO 2631-1
Wk-weighted a_s); at every multiple of 1 / ``spectral.spectrum_rate`` one
``ride/spectrum`` (Welch) per signal.  Stamps are those instants.

Road roughness: it also subscribes ``road/profile`` and runs a
:class:`~ros2_tire_ride.model.roughness.RoughnessAccumulator` on the
distances and elevations (resampled at 25 mm, ASTM E1926 IRI, segments of
``roughness.segment_length``); at every completed segment it publishes
``road/roughness`` (RoadRoughness: the segment's IRI, ISO 8608 class and
G_d(n0), the running IRI since the start), stamped with the road sample that
completed it.  Non-finite road samples are dropped and counted, a malformed
block or one whose sums overflow refused whole and counted, a sequence gap
counted as lost (the interpolation bridges it), a distance that goes back (a
restarted source, a looping bag) or jumps forward over a hole (more than 1 m
and two sample spacings, ``model.roughness.drive_starts``) restarts the
roughness, counted as a reset.
A change of ``roughness.segment_length`` restarts it too.

The prediction is computed in a worker thread.  Under simulated time the
stream waits for it (so every report carries it, and two runs give the same
reports); on the wall clock reports carry NaN until it is ready.  Lost,
non-finite, backwards and restarted input is counted on ``/diagnostics``: one
DiagnosticArray with the ride/state input's status first, then the road/profile
input's (with the latest ``iri_segment_m_per_km``, ``iri_running_m_per_km``,
``iso8608_class``).

Under simulated time the node is a lockstep consumer of both inputs: it joins
once every publisher the graph knows on ride/state and road/profile is matched
(and at least one of the two has one: a suite without the hybrid node, or a bag
without road/profile, is fine), and its progress is the older of the two
inputs' last processed stamps, of the inputs it has received (an input never
received does not hold it back).
"""
from __future__ import annotations

import concurrent.futures
import math
from collections import deque
from dataclasses import dataclass

import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.serialization import deserialize_message

from ros2_tire_ride_msgs.msg import RideComfort, RideState, RideStatistics, RoadProfile, RoadRoughness, Spectrum

from ..cdr import HeaderLayout
from ..model.analyzer import AnalyzerCounters, RideAnalyzer
from ..model.integrator import MAX_SAMPLE_PERIOD_S, block_fault
from ..model.parameters import ParameterError, check_road_band, hybrid_from_flat
from ..model.roughness import RoughnessAccumulator, drive_starts, profile_finite
from ..model.statistics import SIGNAL_UNITS, SIGNALS, ride_prediction
from ..topics import block_size, signals_of
from .common import (
    COMFORT_TOPIC,
    REPORT_QOS,
    ROAD_TOPIC,
    ROUGHNESS_TOPIC,
    SPECTRUM_TOPIC,
    STATE_TOPIC,
    STATS_TOPIC,
    STREAM_QOS,
    InputDiagnostics,
    SchemaParameters,
    release_node,
    run_node,
)
from .lockstep import LockstepReporter

SPECTRAL_PARAMS = ('spectral.window', 'spectral.averaging', 'spectral.report_rate', 'spectral.spectrum_rate',
                   'spectral.segment_length', 'road.model', 'road.n_min', 'road.n_max',
                   'tire.a', 'tire.b', 'tire.h', 'tire.rho', 'tire.E', 'tire.p', 'tire.eta',
                   'vehicle.m_s', 'vehicle.m_w', 'vehicle.k', 'vehicle.c', 'model.harmonics',
                   'model.max_frequency', 'model.integration_rate', 'model.publish_rate',
                   'model.speed_tolerance', 'model.max_gap', 'roughness.segment_length')
ROUGHNESS = {'roughness.segment_length'}
ANALYSIS = {'spectral.window', 'spectral.averaging', 'spectral.report_rate', 'spectral.spectrum_rate',
            'spectral.segment_length', 'model.max_gap', 'model.speed_tolerance'}
POLL_S = 0.005
_FAILED = ((math.nan, math.nan), None)
_NS = 1_000_000_000


@dataclass
class RoadCounters:
    """The road/profile input of the roughness (samples)."""

    received: int = 0
    lost: int = 0
    dropped_nonfinite: int = 0
    dropped_malformed: int = 0
    resets: int = 0
    segments: int = 0

    LOSS = ('lost', 'dropped_nonfinite', 'dropped_malformed', 'resets')

    def as_dict(self) -> dict:
        return dict(self.__dict__)


class SpectralAnalysisNode(Node):
    """Statistics of ride/state beside the model's prediction, and the roughness of road/profile; the analysis
    is in the model layer."""

    def __init__(self):
        super().__init__('spectral_analysis_node')
        self.analyzer = None
        self.params = SchemaParameters(self, SPECTRAL_PARAMS, self._check, self._apply)
        self.sim = bool(self.get_parameter('use_sim_time').value)
        self._pool = concurrent.futures.ThreadPoolExecutor(max_workers=1)
        self._pending = None           # (future, speed)
        self._preds = {}               # speed -> (band, prediction) or _FAILED
        self._held = deque()
        self.analyzer = RideAnalyzer(self.params.values, predict=self._prediction)
        self.pub_stats = self.create_publisher(RideStatistics, STATS_TOPIC, REPORT_QOS)
        self.pub_spec = self.create_publisher(Spectrum, SPECTRUM_TOPIC, REPORT_QOS)
        self.pub_comfort = self.create_publisher(RideComfort, COMFORT_TOPIC, REPORT_QOS)
        self.pub_rough = self.create_publisher(RoadRoughness, ROUGHNESS_TOPIC, REPORT_QOS)
        self.diagnostics = InputDiagnostics(self, 'ride/state input', 'spectral_analysis', AnalyzerCounters.LOSS)
        self.road_diagnostics = InputDiagnostics(self, 'road/profile input', 'spectral_analysis',
                                                 RoadCounters.LOSS, publish=False)
        self.roughness = RoughnessAccumulator(self.params.values['roughness.segment_length'])
        self.road_counters = RoadCounters()
        self._road_seq_next = None
        self._road_last_ns = None      # stamp of the last road sample processed
        self._ride_seen = False
        self._last_segment = None      # the last road/roughness published (kept across restarts)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._poll = self.create_timer(POLL_S, self._poll_pending, clock=steady)
        self._poll.cancel()
        self.diag_timer = self.create_timer(1.0, self._diagnostics, clock=steady)
        self._state_cdr = HeaderLayout(RideState.get_fields_and_field_types())
        self.sub = self.create_subscription(RideState, STATE_TOPIC, self._on_state_raw, STREAM_QOS, raw=True)
        self.road_sub = self.create_subscription(RoadProfile, ROAD_TOPIC, self._on_road, STREAM_QOS)
        pubs = [self.pub_stats, self.pub_spec, self.pub_comfort, self.pub_rough]
        self.lockstep = LockstepReporter(self, [self.sub, self.road_sub], pubs, need_publisher=False,
                                         ready=self._lockstep_ready) if self.sim else None

    # ---- configuration
    def _check(self, values):
        hybrid_from_flat(values, speed=0.0)
        check_road_band(values)
        n = round(float(values['spectral.window']) * float(values['model.integration_rate']))
        if n < 2:
            raise ParameterError('spectral.window', f'{values["spectral.window"]:g} s holds fewer than 2 '
                                 f'samples at model.integration_rate = {values["model.integration_rate"]:g} Hz')

    def _apply(self, values, changed):
        if self.analyzer is None:
            return
        if changed & ANALYSIS:
            self.analyzer = RideAnalyzer(values, predict=self._prediction)
        if changed & ROUGHNESS:
            self.roughness = RoughnessAccumulator(values['roughness.segment_length'])
            self.get_logger().info(f'road roughness restarted: segments of {values["roughness.segment_length"]:g} m')
        if changed - ANALYSIS - ROUGHNESS:
            self._preds = {}               # parameters of the prediction changed

    # ---- lockstep (simulated time)
    def _lockstep_ready(self):
        """None when one of the two inputs has a publisher (the reporter checks that each is matched to every
        publisher the graph knows)."""
        if self.sub.get_publisher_count() + self.road_sub.get_publisher_count() == 0:
            return f'no publisher on {self.sub.topic_name} or {self.road_sub.topic_name}'
        return None

    def _progress(self):
        """Report the stamp up to which both inputs are processed (an input never received does not count)."""
        if self.lockstep is None:
            return
        stamps = []
        if self._ride_seen:
            if self.analyzer.last_stamp_ns is None:
                return                     # ride/state blocks held (the prediction) or none processed yet
            stamps.append(self.analyzer.last_stamp_ns)
        if self._road_last_ns is not None:
            stamps.append(self._road_last_ns)
        if stamps:
            self.lockstep.progress(min(stamps))

    # ---- prediction off the hot path
    def _prediction(self, speed):
        got = self._preds.get(speed)
        if got is None:
            self._request(speed)
            return None
        return None if got is _FAILED else got

    def _request(self, speed):
        if self._pending is None:
            self._pending = (self._pool.submit(ride_prediction, dict(self.params.values), speed), speed)
            self._poll.reset()

    def _poll_pending(self):
        if self._pending is None:
            self._poll.cancel()
            return
        fut, speed = self._pending
        if not fut.done():
            return
        self._pending = None
        self._poll.cancel()
        try:
            self._preds[speed] = fut.result()
        except (ParameterError, ValueError) as exc:
            self.get_logger().error(f'prediction for {speed:g} m/s failed: {exc}')
            self._preds[speed] = _FAILED
        if self.sim:
            self._drain()

    # ---- samples
    def _on_state_raw(self, raw: bytes):
        """ride/state read in place (cdr.py: a third of the time of rclpy's deserialization); an
        encoding it does not read (big-endian, XCDR2), or bytes it cannot, go through rclpy's."""
        try:
            msg = self._state_cdr.decode(raw)
        except ValueError:
            msg = None
        self._on_state(deserialize_message(raw, RideState) if msg is None else msg)

    def _on_state(self, msg):
        self._ride_seen = True
        if self.sim:
            self._held.append(msg)
            self._drain()
            return
        if self._pending is not None:
            self._poll_pending()
        self._push(msg)

    def _drain(self):
        """Simulated time: the blocks wait for the prediction of their speed (deterministic reports)."""
        while self._held and self._pending is None:
            msg = self._held[0]
            speed = self.analyzer.prediction_speed(msg.speed)
            if math.isfinite(speed) and speed not in self._preds:
                self._request(speed)
                return
            self._held.popleft()
            self._push(msg)

    def _push(self, msg):
        t0 = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        try:
            y = signals_of(msg)
        except ValueError:                          # signals of several lengths: refused whole, counted
            self.analyzer.refuse_block(t0, block_size(msg), msg.sequence)
            self._progress()
            return
        reports, spectra = self.analyzer.push(t0, msg.sample_period, y, msg.speed, msg.sequence, msg.bridged)
        for r in reports:
            self._publish_report(r)
        for sp in spectra:
            self._publish_spectra(sp)
        self._progress()

    # ---- road roughness
    def _on_road(self, msg: RoadProfile):
        c = self.road_counters
        t0 = msg.header.stamp.sec * _NS + msg.header.stamp.nanosec
        period = float(msg.sample_period)
        x = np.asarray(msg.distance, dtype=float)
        z = np.asarray(msg.elevation, dtype=float)
        n = max(x.size, z.size)
        c.received += n
        if self._road_seq_next is not None and msg.sequence > self._road_seq_next:
            c.lost += msg.sequence - self._road_seq_next          # bridged by the interpolation
        self._road_seq_next = msg.sequence + n
        if n and block_fault(period, z.size, len(msg.elevation_rate), x.size, need_distance=True) is not None:
            c.dropped_malformed += n
            ok = 0.0 < period <= MAX_SAMPLE_PERIOD_S
            self._road_done(t0 + int(round((n - 1) * period * 1e9)) if ok else None)
            return
        if n == 0:
            return
        idx = np.arange(n)
        good = np.isfinite(x) & np.isfinite(z)
        if not good.all():
            c.dropped_nonfinite += int(n - np.count_nonzero(good))
            x, z, idx = x[good], z[good], idx[good]
        if x.size and not profile_finite(x, z):
            c.dropped_malformed += int(x.size)        # finite values whose arithmetic overflows (1e308 m)
            x = x[:0]
        if x.size:
            starts = set(drive_starts(x, self.roughness.last_distance_m, msg.speed * period).tolist())
            cuts = sorted({0, x.size, *starts})
            for a, b in zip(cuts[:-1], cuts[1:]):
                if a in starts:                             # a restarted source, a looping bag, a hole
                    self.roughness.reset()
                    c.resets += 1
                for seg in self.roughness.push(x[a:b], z[a:b]):
                    i = int(idx[a + seg.sample_index])
                    self._publish_roughness(seg, t0 + int(round(i * period * 1e9)), msg.header.frame_id)
        self._road_done(t0 + int(round((n - 1) * period * 1e9)))

    def _road_done(self, last_ns):
        if last_ns is not None:
            self._road_last_ns = last_ns
        self._progress()

    def _publish_roughness(self, seg, t_ns: int, frame_id: str):
        self.road_counters.segments += 1
        self._last_segment = seg
        m = RoadRoughness()
        m.header.stamp.sec, m.header.stamp.nanosec = divmod(int(t_ns), _NS)
        m.header.frame_id = frame_id
        m.segment_start, m.segment_end = float(seg.start_m), float(seg.end_m)
        m.iri = float(seg.iri_m_per_km)
        m.iso8608_class = seg.iso8608_class
        m.gd_n0 = float(seg.gd_n0_m3)
        m.running_iri = float(seg.running_iri_m_per_km)
        m.running_distance = float(seg.running_length_m)
        m.distance_interval = float(seg.dx_m)
        self.pub_rough.publish(m)

    # ---- reports
    def _publish_report(self, r):
        msg = RideStatistics()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(r.t_ns, 1_000_000_000)
        msg.window_length = r.window
        msg.sample_count = int(r.sample_count)
        msg.samples_lost = int(r.samples_lost)
        msg.samples_bridged = int(r.samples_bridged)
        msg.sample_rate = float(r.sample_rate)
        msg.averaging = r.averaging
        msg.signal_names = list(SIGNALS)
        msg.units = [SIGNAL_UNITS[s] for s in SIGNALS]
        msg.mean_squares = r.mean_squares.tolist()
        msg.rms = r.rms.tolist()
        msg.predicted_mean_squares = r.predicted_mean_squares.tolist()
        msg.band_min_hz, msg.band_max_hz = r.band_hz
        msg.speed = float(r.prediction_speed)
        self.pub_stats.publish(msg)
        c = r.comfort
        m = RideComfort()
        m.header.stamp = msg.header.stamp
        m.weighting = c['weighting']
        for key in ('a_w', 'a_w_predicted', 'running_rms', 'mtvv', 'vdv', 'crest_factor', 'duration'):
            setattr(m, key, float(c[key]))
        for key in ('crest_factor_exceeded', 'mtvv_ratio_exceeded', 'vdv_ratio_exceeded'):
            setattr(m, key, bool(c[key]))
        m.comfort_reactions = list(c['comfort_reactions'])
        self.pub_comfort.publish(m)

    def _publish_spectra(self, sp):
        for name in SIGNALS:
            f, p = sp.psd[name]
            s = Spectrum()
            s.header.stamp.sec, s.header.stamp.nanosec = divmod(sp.t_ns, 1_000_000_000)
            s.signal, s.unit = name, SIGNAL_UNITS[name]
            s.frequency, s.psd = f, p
            s.segment_length, s.averages, s.sample_rate = sp.segment_length, sp.averages, sp.sample_rate
            self.pub_spec.publish(s)

    def _diagnostics(self):
        extra = {}
        if self.analyzer.last_stamp_ns is not None:
            extra['last_stamp_ns'] = str(self.analyzer.last_stamp_ns)
        if self._held:
            extra['held_blocks'] = str(len(self._held))
        road = {}
        if self._road_last_ns is not None:
            road['last_stamp_ns'] = str(self._road_last_ns)
        seg = self._last_segment
        if seg is not None:
            road.update(iri_segment_m_per_km=repr(seg.iri_m_per_km),
                        iri_running_m_per_km=repr(seg.running_iri_m_per_km),
                        iso8608_class=seg.iso8608_class, gd_n0_m3=repr(seg.gd_n0_m3),
                        segment_start_m=repr(seg.start_m), segment_end_m=repr(seg.end_m),
                        running_distance_m=repr(seg.running_length_m))
        road['segment_length_m'] = repr(self.roughness.segment_m)
        road['distance_interval_m'] = repr(self.roughness.dx)
        self.diagnostics.publish(self.analyzer.counters.as_dict(), extra,
                                 also=[self.road_diagnostics.status(self.road_counters.as_dict(), road)])

    def destroy_node(self):
        release_node(self)
        return super().destroy_node()


def main(args=None):
    return run_node(SpectralAnalysisNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
