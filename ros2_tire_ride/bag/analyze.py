"""``tire-ride bag analyze``: the spectral-analysis node's numbers from a recorded bag, without ROS.

The recorded ``ride/state`` blocks go, in bag order, through the same
:class:`~ros2_tire_ride.model.analyzer.RideAnalyzer` the node runs, so every
``ride/statistics`` report the node published is reproduced bit for bit
(:attr:`Analysis.reports`), and the analysis at any instant t (``--end``) is
the window (t - ``spectral.window``, t] of the samples stamped up to t.  The
prediction beside the measurement is the node's too:
:func:`~ros2_tire_ride.model.statistics.ride_prediction` at the speed the model
used.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np

from ..model.analyzer import RideAnalyzer, state_fault
from ..model.parameters import check_road_band
from ..model.statistics import SIGNAL_UNITS, SIGNALS, ride_prediction, welch_psd
from ..topics import block_last_ns, block_size, signals_of
from .errors import BagError
from .reader import BagReader, stamp_ns
from .typestore import STATE_TOPIC, STATE_TYPE, STATS_TOPIC, STATS_TYPE

__all__ = ['Analysis', 'analyze_bag', 'ride_blocks', 'node_reports']


def ride_blocks(bag: BagReader, topic: str | None = None):
    """The RideState messages of an open bag, in bag order: (topic, [decoded messages])."""
    name = bag.find_topic(STATE_TYPE, topic, suffix=STATE_TOPIC)
    return name, [m for _, m in bag.read(name)]


def node_reports(bag: BagReader) -> dict:
    """{stamp ns: RideStatistics} of the bag's ride/statistics, if it has any."""
    try:
        name = bag.find_topic(STATS_TYPE, suffix=STATS_TOPIC)
    except BagError:
        return {}
    return {stamp_ns(m.header.stamp): m for _, m in bag.read(name)}


@dataclass
class Analysis:
    """Result of :func:`analyze_bag` (SI units; signals in SIGNALS order)."""

    bag: str
    topic: str
    fs: float
    window: float
    averaging: str
    sample_count: int
    samples_lost: int
    samples_bridged: int
    t_first: float
    t_last: float
    speed: float
    mean_squares: dict
    rms: dict
    spectra: dict
    counters: dict
    messages: int
    comfort: dict
    reports: list = field(repr=False, default_factory=list)
    window_stamps: np.ndarray = field(repr=False, default=None)
    window_data: np.ndarray = field(repr=False, default=None)
    prediction: dict | None = None
    band_hz: tuple | None = None
    node_report: dict | None = None
    prediction_errors: dict = field(default_factory=dict)     # {speed m/s: why its prediction failed}

    def as_dict(self) -> dict:
        d = {'bag': self.bag, 'topic': self.topic, 'sample_rate_hz': self.fs, 'window_s': self.window,
             'averaging': self.averaging, 'sample_count': self.sample_count, 'samples_lost': self.samples_lost,
             'samples_bridged': self.samples_bridged, 'messages': self.messages, 't_first': self.t_first,
             't_last': self.t_last, 'speed': self.speed, 'signals': list(SIGNALS),
             'units': [SIGNAL_UNITS[s] for s in SIGNALS], 'mean_squares': self.mean_squares, 'rms': self.rms,
             'counters': self.counters, 'comfort': self.comfort, 'reports': len(self.reports),
             'spectra': {s: {'frequency': f.tolist(), 'psd': p.tolist(), 'averages': int(a)}
                         for s, (f, p, a) in self.spectra.items()}}
        if self.prediction is not None:
            d['predicted_mean_squares'] = self.prediction
            d['band_hz'] = list(self.band_hz)
        if self.node_report is not None:
            d['node_report'] = self.node_report
        if self.prediction_errors:
            d['prediction_errors'] = {str(k): v for k, v in self.prediction_errors.items()}
        return d


def analyze_bag(path, values: dict, *, topic: str | None = None, window: float | None = None,
                end: float | None = None, predict: bool = True) -> Analysis:
    """The spectral node's analysis of the bag's ride/state, up to ``end`` (s, default: the last sample).

    ``window`` overrides ``spectral.window``.  The reports the node would have
    made on the way are in :attr:`Analysis.reports`; the node's own report
    stamped ``end``, if the bag holds it, is in :attr:`Analysis.node_report`.
    """
    if predict:
        check_road_band(values)          # (else every prediction was NaN, said as a 96-19.2 Hz band)
    with BagReader(path) as bag:
        name, msgs = ride_blocks(bag, topic)
        recorded = node_reports(bag)
    if not msgs:
        raise BagError(path, f'topic {name} has no messages')
    if end is not None:
        # (nan raised a traceback; past the last sample the window was empty, all NaN, and exited 0)
        last = msgs[-1]
        h = float(last.sample_period)
        last_ns = block_last_ns(stamp_ns(last.header.stamp), block_size(last), h) \
            if math.isfinite(h) and 0 < h <= 3600 else stamp_ns(last.header.stamp)
        if not (math.isfinite(end) and end <= last_ns * 1e-9):
            raise BagError(path, f'--end {end:g} s: allowed up to the last {name} sample, '
                           f'{last_ns * 1e-9:.6f} s')
    failed = {}

    @functools.lru_cache(maxsize=8)
    def predictor(speed):
        try:
            return ride_prediction(values, speed)
        except ValueError as exc:                   # as the node: said, and the reports carry NaN predictions
            failed[speed] = str(exc)
            return None
    predictor = predictor if predict else None
    an = RideAnalyzer(values, predict=predictor, window=window)
    end_ns = None if end is None else int(round(end * 1e9))
    reports = []
    for m in msgs:
        t0 = stamp_ns(m.header.stamp)
        if end_ns is not None and t0 > end_ns:
            break
        try:
            y = signals_of(m)
        except ValueError:                          # signals of several lengths: refused whole, as the node
            an.refuse_block(t0, block_size(m), m.sequence)
            continue
        if end_ns is not None:
            if state_fault(m.sample_period, y.shape) is None:
                n_in = int(np.floor((end_ns - t0) / (m.sample_period * 1e9) + 1e-6)) + 1
                y = y[:n_in]
        r, _ = an.push(t0, m.sample_period, y, m.speed, m.sequence, m.bridged)
        reports += r
    if an.last_stamp_ns is None:
        if end_ns is not None and end_ns < stamp_ns(msgs[0].header.stamp):
            raise BagError(path, f'no {name} sample is stamped at or before --end {end:g} s (first stamp '
                           f'{stamp_ns(msgs[0].header.stamp) * 1e-9:.6f} s)')
        raise BagError(path, f'every message on {name} was dropped (non-finite, malformed or out of order)')
    t_end = an.last_stamp_ns if end_ns is None else end_ns
    snap = an.report_at(t_end)
    stamps, data = an.window_samples()
    seg = int(values['spectral.segment_length'])
    spectra = {s: welch_psd(data[:, j], an.fs, seg) for j, s in enumerate(SIGNALS)} \
        if data.shape[0] >= min(seg, 16) else {}
    res = Analysis(
        bag=str(path), topic=name, fs=an.fs, window=an.window, averaging=an.averaging,
        sample_count=snap.sample_count, samples_lost=snap.samples_lost, samples_bridged=snap.samples_bridged,
        t_first=float(stamps[0] * 1e-9) if stamps.size else math.nan,
        t_last=float(stamps[-1] * 1e-9) if stamps.size else math.nan, speed=float(snap.speed),
        mean_squares=dict(zip(SIGNALS, snap.mean_squares.tolist())), rms=dict(zip(SIGNALS, snap.rms.tolist())),
        spectra=spectra, counters=an.counters.as_dict(), messages=len(msgs), comfort=dict(snap.comfort),
        reports=reports, window_stamps=stamps, window_data=data, prediction_errors=failed)
    if predict:
        res.prediction = {k: float(v) for k, v in zip(SIGNALS, snap.predicted_mean_squares)}
        res.prediction['a_w'] = float(snap.comfort['a_w_predicted'])
        res.band_hz = snap.band_hz
    rec = recorded.get(t_end)
    if rec is not None:
        res.node_report = {'stamp': t_end * 1e-9, 'sample_count': int(rec.sample_count),
                           'mean_squares': dict(zip(rec.signal_names, [float(x) for x in rec.mean_squares])),
                           'predicted_mean_squares': dict(zip(rec.signal_names,
                                                              [float(x) for x in rec.predicted_mean_squares]))}
    return res
