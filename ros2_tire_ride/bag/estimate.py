"""``tire-ride bag estimate``: the ride observer node, offline, over recorded sensors.

The sensor readings of a bag (``imu/data``, ``hub/imu``, ``suspension/travel``
as ``observer.sensors`` asks) and its speed (``road/profile`` blocks or
``odom``, as ``observer.speed_source`` says) go, in bag order, into the
:class:`~ros2_tire_ride.model.estimator.ObserverStream` that
``ride_observer_node`` runs, with ``hold_for_design`` as the node does under
simulated time: the estimates are the node's.  At the end of the data the
instants the fixed lag still holds are estimated too, each with the lag it
has.  If the bag holds the live node's own estimates (``ride/estimate``, a
recording of the running suite), they are read beside the offline ones and
compared at the same stamps (:attr:`BagEstimate.recorded`: with the same
parameters they agree to rounding).  If the bag holds the truth
(``ride/state`` of ``hybrid_model_node`` or ``bag simulate``), the estimates
are compared with it
(:func:`~ros2_tire_ride.model.observer.compare_on_grid`: T_z_lp and the road
elevation in 0.5-20 Hz, the IRI of the true and the estimated road).
With ``smooth`` the readings also go through the fixed-interval (RTS)
smoother of :meth:`~ros2_tire_ride.model.observer.RideObserver.smooth` on the
same design: what only an offline tool can have, every estimate from all the
data (the road's slow part included, which the fixed lag cannot see yet).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..model.estimator import ObserverStream
from ..model.integrator import block_fault
from ..model.observer import RideObserver, compare_on_grid
from ..topics import ESTIMATE_FIELDS, SENSOR_TOPICS, block_last_ns, travel_reading, truth_from_states
from .errors import BagError
from .reader import BagReader, stamp_ns
from .typestore import (
    ESTIMATE_TOPIC,
    ESTIMATE_TYPE,
    IMU_TYPE,
    JOINT_STATE_TYPE,
    ODOM_TOPIC,
    ODOM_TYPE,
    ROAD_TOPIC,
    ROAD_TYPE,
    STATE_TOPIC,
    STATE_TYPE,
)

__all__ = ['BagEstimate', 'estimate_bag']

_TYPES = {'body': IMU_TYPE, 'hub': IMU_TYPE, 'travel': JOINT_STATE_TYPE}


@dataclass
class BagEstimate:
    """What :func:`estimate_bag` found: the estimates (``t_ns``, ``values`` / ``std`` by observer output
    name), the stream's counters, the topics read, and ``truth`` (:func:`compare_to_truth`) or None."""

    bag: str
    sensors: tuple
    lag: float
    rate: float
    topics: dict
    t_ns: np.ndarray
    values: dict
    std: dict
    speed: np.ndarray
    counters: dict
    truth: dict | None = None
    truth_note: str = ''
    wall_s: float = 0.0
    series: dict = field(default_factory=dict)      # the truth at the estimate instants (T_z_lp, Z_r), if any
    smoothed: dict | None = None                    # with smooth: {'values': {...}, 'std': {...}}
    truth_smoothed: dict | None = None
    smooth_note: str = ''
    road: dict = field(default_factory=dict)        # roughness of the estimated road, by 'lagged' / 'smoothed'
    recorded: dict | None = None                    # the live node's recorded estimates (:func:`_recorded`)

    @property
    def lost(self) -> dict:
        return {k: self.counters[k] for k in (*ObserverStream.LOSS, 'malformed_road_blocks') if self.counters.get(k)}

    def as_dict(self, series: bool = False) -> dict:
        d = {'bag': self.bag, 'sensors': '+'.join(self.sensors), 'lag': self.lag, 'rate': self.rate,
             'topics': self.topics, 'estimates': int(self.t_ns.size), 'counters': self.counters,
             'lost': self.lost, 'truth': self.truth, 'truth_note': self.truth_note, 'wall_s': self.wall_s,
             'speeds': sorted({float(v) for v in self.speed}), 'truth_smoothed': self.truth_smoothed,
             'smooth_note': self.smooth_note, 'road': self.road,
             'recorded': None if self.recorded is None else
             {k: v for k, v in self.recorded.items() if k not in ('t_ns', 'values', 'std')}}
        if self.t_ns.size:
            d['t_first'], d['t_last'] = self.t_ns[0] * 1e-9, self.t_ns[-1] * 1e-9
        if series:
            d['t'] = self.t_ns * 1e-9
            d['values'], d['std'], d['truth_series'] = self.values, self.std, self.series
            if self.smoothed is not None:
                d['smoothed'] = self.smoothed
            if self.recorded is not None:
                d['recorded_series'] = {'t': self.recorded['t_ns'] * 1e-9, 'values': self.recorded['values'],
                                        'std': self.recorded['std']}
        return d


def _topic(bag: BagReader, msgtype: str, suffix: str, what: str) -> str:
    """The topic of ``msgtype`` ending in ``suffix`` (imu/data and hub/imu share a type: by name only)."""
    names = sorted(t.name for t in bag.topics() if t.type == msgtype and t.name.endswith('/' + suffix))
    if not names:
        have = ', '.join(f'{t.name} ({t.type})' for t in bag.topics())
        raise BagError(bag.path, f'has no {msgtype} topic ending in {suffix} ({what}); topics: {have}')
    return names[0]


def estimate_bag(path, values: dict, *, sensors=None, lag: float | None = None, speed_source: str | None = None,
                 warmup: float = 5.0, smooth: bool = False) -> BagEstimate:
    """Run the ride observer over the recorded sensors of ``path`` (module doc)."""
    t_wall = time.perf_counter()
    stream = ObserverStream(values, sensors=sensors, lag=lag, hold_for_design=True, auto_build=True, record=smooth,
                            wait_for_speed=True)
    source = speed_source or values['observer.speed_source']
    est = []
    malformed = 0                             # road blocks refused (the node's malformed_road_blocks)
    with BagReader(path) as bag:
        topics = {s: _topic(bag, _TYPES[s], SENSOR_TOPICS[s], f"the {s} sensor of observer.sensors "
                            f"{'+'.join(stream.sensors)}") for s in stream.sensors}
        if source == 'odom':
            topics['speed'] = _topic(bag, ODOM_TYPE, ODOM_TOPIC, 'the speed, observer.speed_source odom')
        else:
            topics['speed'] = _topic(bag, ROAD_TYPE, ROAD_TOPIC, 'the speed, observer.speed_source road')
        sensor_of = {t: s for s, t in topics.items() if s != 'speed'}
        for name, typ, _t, raw in bag.messages(list(topics.values())):
            msg = bag.decode(raw, typ, name)
            if name == topics['speed']:
                t = stamp_ns(msg.header.stamp)
                if source == 'odom':
                    est += stream.push_speed(t, msg.twist.twist.linear.x)
                elif block_fault(msg.sample_period, len(msg.elevation), len(msg.elevation_rate),
                                 len(msg.distance)) is not None:
                    malformed += 1            # as the node: refused whole, its speed not taken
                else:                         # a road block has said the speed up to its last sample
                    est += stream.push_speed(t, msg.speed, block_last_ns(t, len(msg.elevation), msg.sample_period))
            else:
                s, t = sensor_of[name], stamp_ns(msg.header.stamp)
                v = travel_reading(msg) if s == 'travel' else msg.linear_acceleration.z
                est += stream.push_reading(s, t, v)
        est += stream.flush(tail=True)
        states = [m for _, m in bag.read(_state_topic(bag))] if _has_state(bag) else []
        live_topic = bag.find_topic(ESTIMATE_TYPE, suffix=ESTIMATE_TOPIC) \
            if any(t.type == ESTIMATE_TYPE for t in bag.topics()) else None
        live = [m for _, m in bag.read(live_topic)] if live_topic is not None else []
    if not est:
        raise BagError(path, f"no estimates from {', '.join(topics[s] for s in stream.sensors)}: "
                       f"{stream.counters['instants']} instants processed"
                       + (f'; speed refused: {stream.refused[1]}' if stream.refused else ''))
    names = list(est[0].values)
    res = BagEstimate(bag=str(path), sensors=stream.sensors, lag=stream.lag, rate=stream.rate, topics=topics,
                      t_ns=np.array([e.t_ns for e in est], np.int64),
                      values={n: np.array([e.values[n] for e in est]) for n in names},
                      std={n: np.array([e.std[n] for e in est]) for n in names},
                      speed=np.array([e.speed for e in est]),
                      counters={**stream.counters, 'malformed_road_blocks': malformed})
    _compare(res, states, warmup)
    if live:
        res.recorded = _recorded(res, live_topic, live)
    if smooth:
        _smooth(res, stream, states, warmup)
    _road_roughness(res, float(values.get('roughness.segment_length', 100.0)), warmup)
    res.wall_s = time.perf_counter() - t_wall
    return res


def _has_state(bag) -> bool:
    return any(t.type == STATE_TYPE for t in bag.topics())


def _state_topic(bag) -> str:
    return bag.find_topic(STATE_TYPE, suffix=STATE_TOPIC)


def _compare(res: BagEstimate, states, warmup: float) -> None:
    res.truth, res.truth_note, res.series = compare_on_grid(res.t_ns, res.values['T_z_lp'], res.values['Z_r'],
                                                            res.speed, res.rate, truth_from_states(states), warmup)


def _recorded(res: BagEstimate, topic: str, msgs) -> dict:
    """The live node's RideEstimate messages beside the offline estimates: their stamps, values and stds
    (``t_ns``, ``values`` / ``std`` by output name), how many fall on an offline stamp, and there the largest
    difference of each output relative to the offline estimate's RMS (``max_rel_diff``)."""
    t = np.array([stamp_ns(m.header.stamp) for m in msgs], np.int64)
    values = {name: np.array([getattr(m, f) for m in msgs], float) for f, name in ESTIMATE_FIELDS.items()}
    std = {name: np.array([getattr(m, f + '_std') for m in msgs], float) for f, name in ESTIMATE_FIELDS.items()}
    common, i_rec, i_off = np.intersect1d(t, res.t_ns, return_indices=True)
    diff = {}
    for name in ('T_z_lp', 'T_z', 'T_x', 'Z_r', 'a_s'):
        if name in res.values and common.size:
            off = res.values[name][i_off]
            rms = float(np.sqrt(np.mean(off ** 2))) or 1.0
            diff[name] = float(np.max(np.abs(values[name][i_rec] - off)) / rms)
    return {'topic': topic, 'count': int(t.size),
            'matched': int(common.size), 'sensors': sorted({m.sensors for m in msgs}), 'max_rel_diff': diff,
            't_ns': t, 'values': values, 'std': std}


def _road_roughness(res: BagEstimate, segment_m: float, warmup: float) -> None:
    """The estimated road through the roughness tools (:func:`~ros2_tire_ride.model.roughness.profile_roughness`:
    IRI, ISO 8608 class) after ``warmup``: x from the design speed of each estimate."""
    from ..model.roughness import profile_roughness
    W = int(round(warmup * res.rate))
    dt = np.diff(res.t_ns[W:]) * 1e-9
    if dt.size < 2 or np.any(dt <= 0):
        why = 'fewer than 3 estimates after the warm-up' if dt.size < 2 else \
            'the stamps go back (a restart): the road is one drive per run'
        res.road = {'lagged': {'error': why}}
        return
    x = np.concatenate([[0.0], np.cumsum(res.speed[W + 1:] * dt)])
    series = {'lagged': res.values['Z_r']}
    if res.smoothed is not None:
        series['smoothed'] = res.smoothed['values']['Z_r']
    for key, z in series.items():
        try:
            r = profile_roughness(x, np.asarray(z[W:], float), segment_m)
        except ValueError as exc:
            res.road[key] = {'error': str(exc)}
            continue
        iso = r['iso8608'] or {}
        res.road[key] = {'iri_m_per_km': r['iri_m_per_km'], 'length_m': float(x[-1]),
                         'iso8608_class': iso.get('class'), 'gd_n0_m3': iso.get('gd_n0_m3'),
                         'iso8608_error': r['iso8608_error'],
                         'segments_iri_m_per_km': [sg['iri_m_per_km'] for sg in r['segments']]}


def _smooth(res: BagEstimate, stream: ObserverStream, states, warmup: float) -> None:
    """The RTS smoother over the instants the filter stepped, with the measurements it used (one design: one
    speed, no restart)."""
    c = stream.counters
    if c['swaps'] or c['resets']:
        res.smooth_note = f"{c['swaps']} design swaps, {c['resets']} restarts: the smoother runs on one design"
        return
    rows = stream.rows
    k0 = rows[0][0]
    Y = np.full((res.t_ns.size, len(stream.sensors)), np.nan)
    for k, y in rows:
        if y is not None:
            Y[k - k0] = y
    sm = RideObserver(stream.design, lag=0.0).smooth(Y)
    names = list(sm.names)
    res.smoothed = {'values': {n: sm.values[:, i] for i, n in enumerate(names)},
                    'std': {n: sm.std[:, i] for i, n in enumerate(names)}}
    res.truth_smoothed, note, _ = compare_on_grid(res.t_ns, res.smoothed['values']['T_z_lp'],
                                                  res.smoothed['values']['Z_r'], res.speed, res.rate,
                                                  truth_from_states(states), warmup)
    res.smooth_note = note
