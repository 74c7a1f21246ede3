"""``tire-ride bag analyze``: the spectral-analysis node's numbers from a recorded bag, without ROS.

:class:`OfflineSpectral` is the sample path of
:class:`ros2_tire_ride.nodes.spectral_analysis.SpectralAnalysisNode` with
the ROS parts removed: the same ``ride/state`` fields in the same order
(T_z, T_x, Z_u = tire deflection, X_u, Z_s, a_s; thesis ch. 6), the same
drop rules (non-finite values; stamps that do not increase; a jump back by
more than ``model.max_gap`` clears the statistics), the same accumulators
from :mod:`ros2_tire_ride.model.statistics` (``SlidingMeanSquare`` over the
last N = round(window * fs) samples, fs = ``model.publish_rate``, or
``ExponentialMeanSquare`` with time constant ``window``), and Welch spectra
of the same raw window (``welch_psd`` with ``spectral.segment_length``).
Fed the messages in the order the node received them, it holds the node's
state bit for bit.

The prediction beside the measurement is the node's too: E(y^2) of the
truncated modal model's FRF and the road PSD (eq. 6.17 with the physical
one-sided convention) over :func:`prediction_band_hz` at the last speed.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..model.statistics import (SIGNAL_UNITS, SIGNALS, ExponentialMeanSquare, SlidingMeanSquare,
                                welch_psd)
from .errors import BagError
from .reader import BagReader, stamp_sec
from .typestore import STATE_TOPIC, STATE_TYPE, STATS_TOPIC, STATS_TYPE

__all__ = ['FIELDS', 'OfflineSpectral', 'Analysis', 'analyze_bag', 'load_ride_states', 'prediction',
           'plot_analysis', 'last_report']

#: RideState field of each analysed signal (as in the spectral-analysis node).
FIELDS = {'T_z': 't_z', 'T_x': 't_x', 'Z_u': 'tire_deflection', 'X_u': 'x_u', 'Z_s': 'z_s', 'a_s': 'a_s'}


class OfflineSpectral:
    """The spectral-analysis node's per-sample state machine (see module doc)."""

    def __init__(self, values: dict, window: float | None = None):
        self.fs = float(values['model.publish_rate'])
        self.window = float(values['spectral.window'] if window is None else window)
        self.averaging = values['spectral.averaging']
        self.segment_length = int(values['spectral.segment_length'])
        self.max_gap = float(values['model.max_gap'])
        n = int(round(self.window * self.fs))
        if n < 2:
            raise BagError(None, f'spectral.window = {self.window:g} s holds fewer than 2 samples at '
                           f'model.publish_rate = {self.fs:g} Hz')
        self.n = n
        if self.averaging == 'sliding':
            self.stats = SlidingMeanSquare(n, len(SIGNALS))
        else:
            self.stats = ExponentialMeanSquare(self.window, 1.0 / self.fs, len(SIGNALS))
        self._raw = np.zeros((n, len(SIGNALS)))
        self._stamps = np.zeros(n)        # stamps beside the raw window (not in the node: for reports)
        self._raw_pos = 0
        self._raw_count = 0
        self._t_last = None
        self.speed = None
        self.counters = {'received': 0, 'dropped_nonfinite': 0, 'dropped_backwards': 0, 'resets': 0}

    def update(self, t: float, y: np.ndarray, speed: float) -> bool:
        """One ride/state sample (stamp s, signals in SIGNALS order, speed); False if dropped."""
        c = self.counters
        if not (np.all(np.isfinite(y)) and math.isfinite(speed)):
            c['dropped_nonfinite'] += 1
            return False
        if self._t_last is not None and t <= self._t_last:
            if t < self._t_last - self.max_gap:
                c['resets'] += 1
                self.stats.reset()
                self._raw_count = self._raw_pos = 0
            else:
                c['dropped_backwards'] += 1
                return False
        self._t_last = t
        c['received'] += 1
        self.speed = speed
        self.stats.update(y)
        self._raw[self._raw_pos] = y
        self._stamps[self._raw_pos] = t
        self._raw_pos = (self._raw_pos + 1) % self._raw.shape[0]
        self._raw_count = min(self._raw_count + 1, self._raw.shape[0])
        return True

    @property
    def sample_count(self) -> int:
        return int(self.stats.count if self.averaging == 'sliding' else self._raw_count)

    @property
    def mean_square(self) -> np.ndarray:
        return np.array(self.stats.mean_square, dtype=float)

    def window_samples(self) -> np.ndarray:
        """Raw samples in the window, oldest first (the node's ``window_samples``)."""
        if self._raw_count < self._raw.shape[0]:
            return self._raw[:self._raw_count].copy()
        return np.roll(self._raw, -self._raw_pos, axis=0)

    def window_stamps(self) -> np.ndarray:
        if self._raw_count < self._raw.shape[0]:
            return self._stamps[:self._raw_count].copy()
        return np.roll(self._stamps, -self._raw_pos)

    def spectra(self) -> dict:
        """{signal: (frequency Hz, PSD unit^2/Hz, averages)} as the node's ``_spectra`` computes them."""
        data = self.window_samples()
        seg = self.segment_length
        if data.shape[0] < min(seg, 16):
            return {}
        return {name: welch_psd(data[:, j], self.fs, seg) for j, name in enumerate(SIGNALS)}


def prediction(values: dict, speed: float):
    """(band_hz, {signal: predicted mean square, 'a_w': ...}): exactly the spectral node's prediction."""
    from ..model.statistics import ride_prediction
    return ride_prediction(values, speed)


def load_ride_states(bag: BagReader, topic: str | None = None):
    """ride/state of an open bag in bag order: (log t_ns array, stamps s, Y [n x 6], speeds, topic)."""
    name = bag.find_topic(STATE_TYPE, topic, suffix=STATE_TOPIC)
    msgs = bag.read(name)
    n = len(msgs)
    log = np.empty(n, dtype=np.int64)
    t = np.empty(n)
    y = np.empty((n, len(SIGNALS)))
    v = np.empty(n)
    fields = [FIELDS[s] for s in SIGNALS]
    for i, (t_ns, m) in enumerate(msgs):
        log[i] = t_ns
        t[i] = stamp_sec(m.header.stamp)
        y[i] = [getattr(m, f) for f in fields]
        v[i] = m.speed
    return log, t, y, v, name


def last_report(bag: BagReader, before_ns: int | None = None):
    """The last ride/statistics in the bag (optionally before bag time ``before_ns``), decoded, or None."""
    try:
        name = bag.find_topic(STATS_TYPE, suffix=STATS_TOPIC)
    except BagError:
        return None
    best = None
    for t_ns, m in bag.read(name):
        if before_ns is None or t_ns <= before_ns:
            best = (t_ns, m)
    return best


@dataclass
class Analysis:
    """Result of :func:`analyze_bag` (SI units; signals in SIGNALS order)."""

    bag: str
    topic: str
    fs: float
    window: float
    averaging: str
    n_window: int
    sample_count: int
    t_first: float
    t_last: float
    speed: float
    mean_squares: dict
    rms: dict
    spectra: dict
    counters: dict
    messages: int
    stamps: np.ndarray = field(repr=False, default=None)
    samples: np.ndarray = field(repr=False, default=None)
    window_data: np.ndarray = field(repr=False, default=None)
    comfort: dict | None = None
    prediction: dict | None = None
    band_hz: tuple | None = None
    report: dict | None = None

    def as_dict(self) -> dict:
        d = {'bag': self.bag, 'topic': self.topic, 'sample_rate_hz': self.fs, 'window_s': self.window,
             'averaging': self.averaging, 'window_samples': self.n_window, 'sample_count': self.sample_count,
             'messages': self.messages, 't_first': self.t_first, 't_last': self.t_last, 'speed': self.speed,
             'signals': list(SIGNALS), 'units': [SIGNAL_UNITS[s] for s in SIGNALS],
             'mean_squares': self.mean_squares, 'rms': self.rms, 'counters': self.counters,
             'spectra': {s: {'frequency': f.tolist(), 'psd': p.tolist(), 'averages': int(a)}
                         for s, (f, p, a) in self.spectra.items()}}
        if self.prediction is not None:
            d['predicted_mean_squares'] = self.prediction
            d['band_hz'] = list(self.band_hz)
        if self.report is not None:
            d['node_report'] = self.report
        if self.comfort is not None:
            d['comfort'] = self.comfort
        return d


def comfort_of(a_s: np.ndarray, fs: float, n_window: int) -> dict:
    """ISO 2631-1 metrics of recorded a_s as the spectral node forms them (ride/comfort):
    Wk-weighted from the first sample, a_w over the last ``n_window`` samples, MTVV, VDV and
    crest factor over everything."""
    from ..model import comfort
    a = np.asarray(a_s, float)
    a = a[np.isfinite(a)]
    aw, _ = comfort.apply_weighting(a, fs, 'Wk')
    m = comfort.comfort_metrics(aw, fs)
    a_w = float(np.sqrt(np.mean(aw[-n_window:] ** 2))) if aw.size else math.nan
    return {'weighting': 'Wk', 'a_w': a_w, 'mtvv': float(m.mtvv), 'vdv': float(m.vdv),
            'crest_factor': float(m.crest_factor), 'duration': float(m.duration),
            'crest_factor_exceeded': bool(m.crest_factor_exceeded),
            'mtvv_ratio_exceeded': bool(m.mtvv_ratio_exceeded), 'vdv_ratio_exceeded': bool(m.vdv_ratio_exceeded),
            'comfort_reactions': list(comfort.comfort_reaction(a_w))}


def analyze_bag(path, values: dict, *, topic: str | None = None, window: float | None = None,
                end: float | None = None, predict: bool = True) -> Analysis:
    """The spectral node's statistics over ride/state of the bag at ``path``.

    ``end`` (s, header stamp): feed the samples in bag order up to the last
    one stamped <= ``end`` (default: all), i.e. the node's state had it
    stopped receiving there.  ``window`` overrides ``spectral.window``.
    """
    with BagReader(path) as bag:
        log, t, y, v, name = load_ride_states(bag, topic)
        rep = last_report(bag)
    if not len(t):
        raise BagError(path, f'topic {name} has no messages')
    sp = OfflineSpectral(values, window)
    stop = len(t)
    if end is not None:
        idx = np.nonzero(t <= end)[0]
        if not len(idx):
            raise BagError(path, f'no {name} sample is stamped at or before --end {end:g} s '
                           f'(first stamp {t[0]:.6f} s)')
        stop = int(idx[-1]) + 1
    for i in range(stop):
        sp.update(t[i], y[i], v[i])
    if sp.counters['received'] == 0:
        raise BagError(path, f'every message on {name} was dropped (non-finite or out of order)')
    ms = sp.mean_square
    ts = sp.window_stamps()
    res = Analysis(
        bag=str(path), topic=name, fs=sp.fs, window=sp.window, averaging=sp.averaging, n_window=sp.n,
        sample_count=sp.sample_count, t_first=float(ts[0]), t_last=float(ts[-1]), speed=float(sp.speed),
        mean_squares={s: float(ms[j]) for j, s in enumerate(SIGNALS)},
        rms={s: float(math.sqrt(max(ms[j], 0.0))) for j, s in enumerate(SIGNALS)},
        spectra=sp.spectra(), counters=dict(sp.counters), messages=len(t),
        stamps=t[:stop], samples=y[:stop], window_data=sp.window_samples())
    res.comfort = comfort_of(y[:stop, SIGNALS.index('a_s')], sp.fs, sp.n)
    if predict:
        band, pred = prediction(values, float(sp.speed))
        res.prediction, res.band_hz = pred, (float(band[0]), float(band[1]))
        res.comfort['a_w_predicted'] = float(pred['a_w'])
    if rep is not None:
        t_ns, m = rep
        res.report = {'stamp': stamp_sec(m.header.stamp), 'sample_count': int(m.sample_count),
                      'window_length': float(m.window_length), 'averaging': m.averaging,
                      'signals': list(m.signal_names), 'mean_squares': [float(x) for x in m.mean_squares],
                      'predicted_mean_squares': [float(x) for x in m.predicted_mean_squares]}
    return res


def plot_analysis(a: Analysis, path) -> None:
    """PNG: the window's time histories (left) and Welch spectra beside the mean squares (right)."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(SIGNALS), 2, figsize=(12, 2.2 * len(SIGNALS)), squeeze=False)
    data = a.window_data
    n = data.shape[0]
    tt = np.arange(n) / a.fs + (a.t_last - (n - 1) / a.fs if n else 0.0)
    for j, s in enumerate(SIGNALS):
        ax = axes[j][0]
        ax.plot(tt, data[:, j], lw=0.6)
        ax.set_ylabel(f'{s} [{SIGNAL_UNITS[s]}]')
        ax.set_title(f'{s}: RMS {a.rms[s]:.4g} {SIGNAL_UNITS[s]}'
                     + (f' (predicted {math.sqrt(a.prediction[s]):.4g})' if a.prediction else ''), fontsize=9)
        ax.grid(alpha=0.3)
        ax = axes[j][1]
        if s in a.spectra:
            f, p, n_avg = a.spectra[s]
            m = f > 0
            ax.loglog(f[m], p[m], lw=0.8)
            ax.set_title(f'Welch PSD, {n_avg} averages', fontsize=9)
        ax.set_ylabel(f'[{SIGNAL_UNITS[s]}^2/Hz]')
        ax.grid(alpha=0.3, which='both')
    axes[-1][0].set_xlabel('time [s]')
    axes[-1][1].set_xlabel('frequency [Hz]')
    fig.suptitle(f'{a.bag}: {a.topic}, {a.averaging} window {a.window:g} s ({a.sample_count} samples), '
                 f'speed {a.speed:g} m/s', fontsize=10)
    fig.tight_layout()
    try:
        fig.savefig(path, dpi=90)
    except OSError as exc:
        raise BagError(path, f'cannot write the plot: {exc.strerror}') from None
    finally:
        plt.close(fig)
