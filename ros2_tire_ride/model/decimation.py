"""Anti-alias decimation of the integration-rate outputs to the publish rate.

The hybrid model is integrated at ``model.integration_rate`` f_s and the
single-sample outputs a vehicle stack consumes (``ride/contact_force``,
``ride/body_acceleration``) go out at ``model.publish_rate`` f_p = f_s / R.
Taking every R-th knot would fold everything above f_p / 2 into the output
band (the road excites the model up to v n_max, 192 Hz at 19.2 m/s).  So the
outputs go through a linear-phase FIR low-pass first (:func:`design`):

* passband 0 .. 0.4 f_p flat to +-0.1 dB;
* at least 40 dB rejection from 0.6 f_p to f_s / 2, which holds everything
  that folds into the passband after decimation by R (f folds to
  |f - k f_p| <= 0.4 f_p only for f >= 0.6 f_p);
* the shortest odd length meeting both (Parks-McClellan, ``scipy.signal.remez``,
  checked on a dense grid with margin), so the group delay D = (N - 1) / 2
  knots is as small as a linear-phase filter allows (the length grows as
  1 / transition width): N = 105, D = 52 knots = 26 ms at the default 2000 / 200 Hz.

Linear phase delays every frequency by the same D, so a decimated sample
represents one instant: the knot D steps before the newest knot it uses.  The
node stamps it with that instant (a minimum-phase filter would be shorter in
latency but delay each frequency differently: no instant to stamp).  The
integrator picks the instants D knots before its output knots (the multiples
of 1 / f_p), so a sample is complete exactly when a road block ending on a
multiple is in: 26 ms after its instant, not up to a block later.
:class:`StreamingDecimator` applies the filter to blocks of knots and returns
the output knots whose window is complete.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
import scipy.signal

__all__ = ['FirDesign', 'design', 'StreamingDecimator', 'PASSBAND', 'STOPBAND', 'RIPPLE_DB',
           'REJECTION_DB']

#: passband edge and stopband start as fractions of the output rate f_p
PASSBAND, STOPBAND = 0.4, 0.6
#: passband flatness (+- dB) and stopband rejection (dB) the design guarantees
RIPPLE_DB, REJECTION_DB = 0.1, 40.0
_MARGIN_DB = 0.5          # rejection margin of the design over REJECTION_DB (grid-safe)
_RIPPLE_MARGIN_DB = 0.005  # and of its flatness under RIPPLE_DB
_GRID = 16384             # frequency points of the design check


@dataclass(frozen=True)
class FirDesign:
    """Linear-phase low-pass for decimation by ``ratio`` at ``sample_rate`` (Hz).

    ``taps`` (odd length N), ``delay`` D = (N - 1) / 2 knots; measured
    ``ripple_db`` (max |20 log10 |H|| in the passband) and ``rejection_db``
    (min attenuation from STOPBAND f_p to f_s / 2).
    """

    taps: np.ndarray
    ratio: int
    sample_rate: float
    ripple_db: float
    rejection_db: float

    @property
    def delay(self) -> int:
        return (self.taps.size - 1) // 2

    @property
    def delay_s(self) -> float:
        return self.delay / self.sample_rate

    @property
    def output_rate(self) -> float:
        return self.sample_rate / self.ratio

    def response(self, f_hz) -> np.ndarray:
        """Complex frequency response at ``f_hz`` (Hz)."""
        return scipy.signal.freqz(self.taps, worN=np.atleast_1d(np.asarray(f_hz, float)),
                                  fs=self.sample_rate)[1]


def _measure(taps: np.ndarray, fs: float, fp: float):
    """(ripple dB, rejection dB) of ``taps`` on the grid k fs / (2 _GRID), k = 0 .. _GRID: the bins of one
    zero-padded real FFT (the same values as ``freqz`` on that grid, in a twelfth of its time)."""
    f = np.arange(_GRID + 1) * (fs / (2 * _GRID))
    a = np.abs(np.fft.rfft(taps, 2 * _GRID))
    ripple = float(np.max(np.abs(20 * np.log10(a[f <= PASSBAND * fp]))))
    stop = a[f >= STOPBAND * fp]
    rejection = float(-20 * np.log10(max(stop.max(), 1e-300))) if stop.size else math.inf
    return ripple, rejection


@functools.lru_cache(maxsize=16)
def design(sample_rate: float, ratio: int) -> FirDesign:
    """The shortest linear-phase FIR meeting the spec above for decimation by ``ratio``.

    ``ratio = 1`` (publish rate = integration rate) needs no filter: taps [1].
    """
    ratio = int(ratio)
    fs = float(sample_rate)
    if ratio < 1:
        raise ValueError(f'decimation ratio must be >= 1, got {ratio}')
    if ratio == 1:
        return FirDesign(np.ones(1), 1, fs, 0.0, math.inf)
    fp = fs / ratio
    delta_p = 10 ** (RIPPLE_DB / 20) - 1
    delta_s = 10 ** (-(REJECTION_DB + _MARGIN_DB) / 20)
    bands = [0.0, PASSBAND * fp, STOPBAND * fp, fs / 2]

    def meeting(n: int) -> FirDesign | None:
        for weight in (delta_p / delta_s, 0.75 * delta_p / delta_s, 1.5 * delta_p / delta_s):
            try:
                taps = scipy.signal.remez(n, bands, [1.0, 0.0], weight=[1.0, weight], fs=fs, maxiter=100)
            except ValueError:          # remez failed to converge for this length
                continue
            ripple, rejection = _measure(taps, fs, fp)
            if ripple <= RIPPLE_DB - _RIPPLE_MARGIN_DB and rejection >= REJECTION_DB + _MARGIN_DB:
                return FirDesign(taps, ratio, fs, ripple, rejection)
        return None

    # from Kaiser's estimate of the equiripple length (which the checked margins put 10-20 % short): upwards
    # to the first length that meets the spec, or, if the estimate does, downwards while a shorter one does
    df = (STOPBAND - PASSBAND) * fp / fs
    n0 = max(int((-20 * math.log10(math.sqrt(delta_p * delta_s)) - 13) / (14.6 * df)) | 1, 3)
    best = meeting(n0)
    if best is not None:
        while best.taps.size > 3 and (shorter := meeting(best.taps.size - 2)) is not None:
            best = shorter
        return best
    for n in range(n0 + 2, 40 * ratio + 3, 2):
        if (best := meeting(n)) is not None:
            return best
    raise ValueError(f'no decimation filter for {fs:g} Hz / {ratio} within {40 * ratio + 1} taps')


class StreamingDecimator:
    """Applies a :class:`FirDesign` to a stream of knots (rows of outputs), block by block.

    Knot k (counted from the last :meth:`reset`) is an output knot when
    ``(k + phase) % ratio == 0``; its filtered value needs knots k - D .. k + D
    and is returned once knot k + D has been added.  Before the first knot the
    stream is taken as constant at the first knot's value (the integration
    starts in static equilibrium), so the first outputs come D knots after the
    start with no transient.
    """

    def __init__(self, fir: FirDesign, n_outputs: int):
        self.fir = fir
        self.n_outputs = int(n_outputs)
        self._taps = fir.taps[::-1].copy()       # correlation form: y_k = taps_rev . x[k-D .. k+D]
        self.reset(0)

    def reset(self, phase: int) -> None:
        """Start a new stream whose knot 0 has output phase ``phase``."""
        self.phase = int(phase) % self.fir.ratio
        self._hist = np.empty((0, self.n_outputs))      # the last 2D knots
        self._k = 0                   # knots seen
        self._next = (-self.phase) % self.fir.ratio       # the next output knot to emit

    def push(self, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Add knots ``y`` (n x outputs); return (indices of the output knots now complete, values)."""
        y = np.asarray(y, float)
        D = self.fir.delay
        if y.shape[0] == 0:
            return np.empty(0, int), np.empty((0, self.n_outputs))
        if self._k == 0:                       # constant past at the first value: knots -D .. -1
            self._hist = np.repeat(y[:1], D, axis=0)
        buf = np.concatenate([self._hist, y])
        base = self._k - self._hist.shape[0]   # buf[i] is knot base + i
        self._k += y.shape[0]
        last = self._k - 1 - D                 # newest knot whose window is complete
        R = self.fir.ratio
        if last < self._next:
            idx = np.empty(0, int)
        else:
            idx = np.arange(self._next, last + 1, R)
            self._next = int(idx[-1]) + R
        # keep what the next output's window needs: knots from next - D on
        keep = min(buf.shape[0], max(self._k - (self._next - D), 0))
        self._hist = buf[buf.shape[0] - keep:]
        if not idx.size:
            return idx, np.empty((0, self.n_outputs))
        if D == 0:
            return idx, buf[idx - base].copy()
        # window of output knot j: knots j - D .. j + D = buf[j - D - base ...], one sum of products per
        # output and knot (einsum's on windows of one layout, whatever their number: the stream does not
        # depend on how it is cut into blocks)
        if idx.size == 1:                       # (the node's block: the window as a view, the same sums)
            j = int(idx[0]) - D - base
            return idx, np.einsum('on,n->o', buf[j:j + 2 * D + 1].T, self._taps)[None, :]
        # the output knots are R apart: their windows are every R-th of the sliding ones (a view, no copy)
        j0 = int(idx[0]) - D - base
        win = np.lib.stride_tricks.sliding_window_view(buf, 2 * D + 1, axis=0)[j0:j0 + R * idx.size:R]
        return idx, np.einsum('kon,n->ko', win, self._taps)           # knots x outputs x taps -> knots x outputs
