"""The spectral analysis of the ride stream, shared by ``spectral_analysis_node`` and ``tire-ride bag analyze``.

:class:`RideAnalyzer` takes the ``ride/state`` blocks (full integration-rate
samples of T_z, T_x, Z_u, X_u, Z_s, a_s; see :mod:`~ros2_tire_ride.model.integrator`)
and produces, at fixed instants of the stream's own time, what the node
publishes:

* :class:`RideReport` at every multiple t of 1 / ``spectral.report_rate``:
  the mean squares over exactly the samples stamped in (t - window, t]
  (``spectral.averaging`` = sliding; or the exponentially weighted mean
  square with time constant ``window`` at t), how many of those samples were
  lost in transport or bridged over a hole of the road stream, the
  frequency-domain prediction for the speed in force, and the ISO 2631-1
  comfort of a_s (Wk: a_w over the window beside its prediction; running
  r.m.s. tau = 1 s, MTVV, VDV and crest factor since the start).
* :class:`RideSpectra` at every multiple of 1 / ``spectral.spectrum_rate``:
  Welch PSDs of the window's samples.

A report for t is made once the first sample stamped at or after t has
arrived (the stream is in order), so it never depends on when a timer
fired, and fed the same blocks the node and the offline tool give the same
numbers bit for bit.  Input rules: non-finite samples (and samples whose
fourth power, the VDV's, would be: beyond 1e75) are dropped and counted; a
stamp that goes back by more than ``model.max_gap`` (a looping bag) starts
afresh, smaller steps back are dropped and counted; a block whose
``sequence`` skips samples counts them as lost; a malformed block
(:func:`state_fault`: a sample period outside the integration rates the schema
allows, signals not n x 6) is refused whole and counted, its sequence still
counting (:meth:`RideAnalyzer.refuse_block`), and so is a block whose
``sequence`` says more samples are missing than the gap since the last sample's
stamp leaves room for (a source that rebased its count: the stream goes on
from it).
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from . import comfort
from .parameters import SPECS
from .statistics import COMFORT_WEIGHTING, SIGNAL_UNITS, SIGNALS, welch_psd

__all__ = ['RideAnalyzer', 'RideReport', 'RideSpectra', 'AnalyzerCounters', 'state_fault']

_NS = 1_000_000_000
_RATE = SPECS['model.integration_rate']
#: a sample beyond this magnitude is dropped as non-finite: its fourth power (VDV) overflows, and one a_s of
#: 1e200 made a_w, MTVV and VDV infinite for the rest of the run
_LARGEST = 1e75


def state_fault(period, shape) -> str | None:
    """Why a ride block (sample period ``period`` s, signals of ``shape``) is malformed, or None: the period
    must be that of an integration rate the schema allows (``model.integration_rate``), the signals n x 6
    (SIGNALS order)."""
    lo, hi = 1.0 / _RATE.maximum, 1.0 / _RATE.minimum
    if not (isinstance(period, (int, float)) and lo <= period <= hi):        # (a NaN fails the comparison)
        return (f'sample_period {period!r} s is outside the allowed range [{lo:g}, {hi:g}] s '
                f'(model.integration_rate {_RATE.minimum:g} .. {_RATE.maximum:g} Hz)')
    if len(shape) != 2 or shape[1] != len(SIGNALS):
        return f'signals of shape {tuple(shape)}, n x {len(SIGNALS)} wanted'
    return None


@dataclass
class AnalyzerCounters:
    received: int = 0
    lost: int = 0
    dropped_nonfinite: int = 0
    dropped_backwards: int = 0
    dropped_malformed: int = 0
    resets: int = 0

    LOSS = ('lost', 'dropped_nonfinite', 'dropped_backwards', 'dropped_malformed', 'resets')

    def as_dict(self) -> dict:
        return dict(self.__dict__)


@dataclass
class RideReport:
    """Statistics of the window (t - window, t], t = ``t_ns`` (signals in SIGNALS order)."""

    t_ns: int
    window: float
    averaging: str
    sample_rate: float
    sample_count: int
    samples_lost: int
    samples_bridged: int
    mean_squares: np.ndarray
    speed: float
    prediction_speed: float
    band_hz: tuple
    predicted_mean_squares: np.ndarray
    comfort: dict = field(default_factory=dict)

    @property
    def rms(self) -> np.ndarray:
        return np.sqrt(np.maximum(self.mean_squares, 0.0))

    def as_dict(self) -> dict:
        return {'stamp': self.t_ns * 1e-9, 'window_s': self.window, 'averaging': self.averaging,
                'sample_rate_hz': self.sample_rate, 'sample_count': self.sample_count,
                'samples_lost': self.samples_lost, 'samples_bridged': self.samples_bridged,
                'signals': list(SIGNALS), 'units': [SIGNAL_UNITS[s] for s in SIGNALS],
                'mean_squares': dict(zip(SIGNALS, self.mean_squares.tolist())),
                'rms': dict(zip(SIGNALS, self.rms.tolist())), 'speed': self.speed,
                'prediction_speed': self.prediction_speed, 'band_hz': list(self.band_hz),
                'predicted_mean_squares': dict(zip(SIGNALS, self.predicted_mean_squares.tolist())),
                'comfort': self.comfort}


@dataclass
class RideSpectra:
    """Welch PSDs of the window ending at ``t_ns``: {signal: (frequency Hz, PSD unit^2/Hz)}."""

    t_ns: int
    sample_rate: float
    segment_length: int
    averages: int
    psd: dict


class RideAnalyzer:
    """Rolling statistics, spectra and comfort of the ride stream (see the module doc).

    ``values``: the schema values (``spectral.*``, ``model.max_gap``,
    ``model.speed_tolerance``).  ``predict(speed)`` returns (band_hz, {signal:
    mean square, 'a_w': ...}) or None while it is not available yet (the
    report then carries NaN).  ``window`` overrides ``spectral.window``.
    """

    def __init__(self, values: dict, predict=None, window: float | None = None):
        self.window = float(values['spectral.window'] if window is None else window)
        self.averaging = values['spectral.averaging']
        self.report_ns = int(round(_NS / float(values['spectral.report_rate'])))
        self.spectrum_ns = int(round(_NS / float(values['spectral.spectrum_rate'])))
        self.segment_length = int(values['spectral.segment_length'])
        self.max_gap_ns = int(round(float(values['model.max_gap']) * _NS))
        self.speed_tolerance = float(values['model.speed_tolerance'])
        self.window_ns = int(round(self.window * _NS))
        self.predict = predict
        self.counters = AnalyzerCounters()
        self.fs = None
        self._seq_next = None
        self._reset_stream()

    # ---- state
    def _reset_stream(self):
        self._chunks = deque()       # [stamps int64, samples n x 6 (SIGNALS), Wk-weighted a_s or None]
        self._unweighed = []         # the chunks whose a_s is not weighted yet
        self._losses = []            # [(stamp ns, samples lost just before it)]
        self._bridged = []           # [(stamp of a block's last sample, its bridged samples)]
        self._t_last = None
        self._next_report = self._next_spectrum = None
        self._ema = None
        self._ema_zi = None
        self.speed = math.nan
        self.pred_speed = None
        if self.fs is not None:
            self._make_comfort()

    def _make_comfort(self):
        self.weighting = comfort.WeightingFilter(COMFORT_WEIGHTING, self.fs)
        self.comfort = comfort.ComfortAccumulator(self.fs, tau=1.0)
        self._alpha = 1.0 - math.exp(-1.0 / (self.fs * self.window))

    @property
    def last_stamp_ns(self) -> int | None:
        return self._t_last

    def prediction_speed(self, speed: float) -> float:
        """The speed whose prediction a report at ``speed`` uses (a new one when it moved by more than
        ``model.speed_tolerance``)."""
        if self.pred_speed is None or abs(speed - self.pred_speed) > self.speed_tolerance:
            return float(speed)
        return self.pred_speed

    # ---- input
    def _jump(self, sequence, n: int) -> int:
        """Samples the ``sequence`` of a block of ``n`` says were lost before it (0: none, or no count yet)."""
        if sequence is None or self._seq_next is None or not n or sequence <= self._seq_next:
            return 0
        return int(sequence - self._seq_next)

    def _room(self, t0_ns: int, h: float | None) -> float:
        """Samples the stamps leave room for between the last sample taken and ``t0_ns`` at ``h`` s (0 without
        a last sample or a period: then no jump of the sequence is a loss)."""
        if self._t_last is None or not h:
            return 0.0
        return (int(t0_ns) - self._t_last) / (h * 1e9) - 1.0

    def refuse_block(self, t0_ns: int, n: int, sequence: int | None = None) -> None:
        """Count a ride block stamped ``t0_ns`` of ``n`` samples refused whole (malformed: :func:`state_fault`,
        or signals of several lengths): its sequence still counts, so what follows is not counted lost; a
        jump of the sequence before it is a loss as far as the stamps leave room for one."""
        c = self.counters
        jump = self._jump(sequence, n)
        if jump and jump <= self._room(t0_ns, 1.0 / self.fs if self.fs else None) + 0.5:
            self._losses.append((int(t0_ns), jump))
            c.lost += jump
        if sequence is not None:
            self._seq_next = int(sequence) + int(n)
        c.dropped_malformed += int(n)

    def push(self, t0_ns: int, h: float, y: np.ndarray, speed: float, sequence: int | None = None,
             bridged: int = 0):
        """One ride block: samples at ``t0_ns + i h`` (s), ``y`` n x 6 in SIGNALS order.

        Returns (reports, spectra) made by this block, in time order.
        """
        y = np.asarray(y, float)
        if state_fault(h, y.shape) is not None:
            self.refuse_block(t0_ns, y.shape[0] if y.ndim else 0, sequence)
            return [], []
        c = self.counters
        n = y.shape[0]
        stamps = int(t0_ns) + np.round(np.arange(n) * (float(h) * 1e9)).astype(np.int64)
        jump = self._jump(sequence, n)
        if jump and jump > self._room(t0_ns, h) + 0.5:
            if self._t_last is not None and stamps[0] > self._t_last:
                # more samples missing than the stamps leave room for: the sequence is wrong, not the samples
                self._seq_next = None               # (so none is counted lost; the count goes on from it)
                self.refuse_block(t0_ns, n, sequence)
                return [], []
            jump = 0                                # no sample before it, or a stream going back: no loss
        if sequence is not None:
            if jump:
                self._losses.append((int(stamps[0]), jump))
                c.lost += jump
            self._seq_next = int(sequence) + n
        if n == 0:
            return [], []
        fs = 1.0 / float(h)
        if self.fs is None or abs(fs - self.fs) > 1e-9 * fs:
            self.fs = fs
            self._reset_stream()
        if not math.isfinite(speed):
            c.dropped_nonfinite += n
            return [], []
        if not np.isfinite(y).all() or np.abs(y).max(initial=0.0) > _LARGEST:
            ok = np.all(np.abs(y) <= _LARGEST, axis=1)              # (False for NaN)
            c.dropped_nonfinite += int(n - ok.sum())
            stamps, y = stamps[ok], y[ok]
        reports, spectra = [], []
        if self._t_last is not None and stamps.size and stamps[0] <= self._t_last:
            if stamps[0] < self._t_last - self.max_gap_ns:          # a jump back: start afresh
                c.resets += 1
                self._reset_stream()
            else:
                keep = stamps > np.maximum.accumulate(np.concatenate(([self._t_last], stamps)))[:-1]
                c.dropped_backwards += int((~keep).sum())
                stamps, y = stamps[keep], y[keep]
        if not stamps.size:
            return reports, spectra
        if bridged:
            self._bridged.append((int(stamps[-1]), int(bridged)))
        self.speed = float(speed)
        if self._next_report is None:
            self._next_report = -(-int(stamps[0]) // self.report_ns) * self.report_ns
            self._next_spectrum = -(-int(stamps[0]) // self.spectrum_ns) * self.spectrum_ns
        # split at the report and spectrum instants inside the block; an instant is complete once a
        # sample at or after it has arrived
        start = 0
        while True:
            t_cut = min(self._next_report, self._next_spectrum)
            stop = int(np.searchsorted(stamps, t_cut, side='right'))
            if stop > start:
                self._add(stamps[start:stop], y[start:stop])
                start = stop
            if start == stamps.size and self._t_last < t_cut:
                break
            self._evict(t_cut - self.window_ns)
            if t_cut == self._next_report:
                reports.append(self._report(t_cut))
                self._next_report += self.report_ns
            if t_cut == self._next_spectrum:
                sp = self._spectra(t_cut)
                if sp is not None:
                    spectra.append(sp)
                self._next_spectrum += self.spectrum_ns
        return reports, spectra

    def _add(self, stamps, y):
        chunk = [stamps, y, None]
        self._chunks.append(chunk)
        self._unweighed.append(chunk)
        self._t_last = int(stamps[-1])
        self.counters.received += stamps.size
        self._evict(self._t_last - self.window_ns)

    def _weigh(self):
        """Wk-weight a_s of the chunks not weighted yet, in one filter call (sample by sample the same),
        and feed the comfort metrics and the exponential mean squares."""
        if not self._unweighed:
            return
        y = np.concatenate([c[1] for c in self._unweighed])
        aw = self.weighting.process(y[:, SIGNALS.index('a_s')])
        self.comfort.update(aw)
        if self.averaging == 'exponential':
            import scipy.signal
            q = y * y
            if self._ema is None:
                self._ema = q[0].copy()
            zi = ((1.0 - self._alpha) * self._ema)[None, :]
            ema, _ = scipy.signal.lfilter([self._alpha], [1.0, -(1.0 - self._alpha)], q, axis=0, zi=zi)
            self._ema = ema[-1].copy()
        i = 0
        for c in self._unweighed:
            c[2] = aw[i:i + c[0].size]
            i += c[0].size
        self._unweighed.clear()

    def _evict(self, t_cut: int):
        """Drop the samples stamped at or before ``t_cut`` (s ns)."""
        chunks = self._chunks
        if chunks and chunks[0][0][0] <= t_cut:
            if chunks[0][2] is None:
                self._weigh()                      # every sample is weighted before it leaves
            while chunks and chunks[0][0][-1] <= t_cut:
                chunks.popleft()
            if chunks and chunks[0][0][0] <= t_cut:
                s_, y_, aw_ = chunks[0]
                i = int(np.searchsorted(s_, t_cut, side='right'))
                chunks[0] = [s_[i:], y_[i:], aw_[i:]]
        while self._losses and self._losses[0][0] <= t_cut:
            self._losses.pop(0)
        while self._bridged and self._bridged[0][0] <= t_cut:
            self._bridged.pop(0)

    def window_samples(self) -> tuple[np.ndarray, np.ndarray]:
        """(stamps ns, samples n x 6) of the current window, oldest first."""
        if not self._chunks:
            return np.empty(0, np.int64), np.empty((0, len(SIGNALS)))
        return (np.concatenate([c[0] for c in self._chunks]), np.concatenate([c[1] for c in self._chunks]))

    # ---- output
    def _prediction(self):
        self.pred_speed = self.prediction_speed(self.speed)
        pred = self.predict(self.pred_speed) if self.predict is not None else None
        return pred

    def _report(self, t_ns: int) -> RideReport:
        self._weigh()
        y = np.concatenate([c[1] for c in self._chunks]) if self._chunks else np.empty((0, len(SIGNALS)))
        n = y.shape[0]
        if self.averaging == 'exponential':
            ms = self._ema.copy()
        else:
            ms = np.mean(y ** 2, axis=0) if n else np.full(len(SIGNALS), math.nan)
        aw = np.concatenate([c[2] for c in self._chunks]) if n else np.empty(0)
        pred = self._prediction()
        if pred is None:
            band, pms, aw_pred = (math.nan, math.nan), np.full(len(SIGNALS), math.nan), math.nan
        else:
            band, p = pred
            pms, aw_pred = np.array([p[s] for s in SIGNALS]), float(p['a_w'])
        a_w = float(math.sqrt(np.mean(aw ** 2))) if n else math.nan
        r = self.comfort.result()
        cm = {'weighting': COMFORT_WEIGHTING, 'a_w': a_w, 'a_w_predicted': aw_pred,
              'running_rms': float(self.comfort.current_running_rms), 'mtvv': float(r.mtvv),
              'vdv': float(r.vdv), 'crest_factor': float(r.crest_factor), 'duration': float(r.duration),
              'crest_factor_exceeded': bool(r.crest_factor_exceeded),
              'mtvv_ratio_exceeded': bool(r.mtvv_ratio_exceeded),
              'vdv_ratio_exceeded': bool(r.vdv_ratio_exceeded),
              'comfort_reactions': list(comfort.comfort_reaction(a_w)) if n else []}
        return RideReport(t_ns, self.window, self.averaging, self.fs, n,
                          sum(k for _, k in self._losses), sum(k for _, k in self._bridged), ms,
                          self.speed, self.pred_speed, (float(band[0]), float(band[1])), pms, cm)

    def _spectra(self, t_ns: int) -> RideSpectra | None:
        _, data = self.window_samples()
        seg = self.segment_length
        if data.shape[0] < min(seg, 16):
            return None
        psd, n_avg = {}, 0
        for j, name in enumerate(SIGNALS):
            f, p, n_avg = welch_psd(data[:, j], self.fs, seg)
            psd[name] = (f, p)
        return RideSpectra(t_ns, self.fs, int(min(seg, data.shape[0])), int(n_avg), psd)

    def report_at(self, t_ns: int) -> RideReport:
        """The report for the window ending at ``t_ns`` (at or after the last sample pushed)."""
        self._evict(int(t_ns) - self.window_ns)
        return self._report(int(t_ns))
