"""Command line of the bag tools: ``ride_bag {record,play,info,analyze,simulate,estimate,iri,reindex}``,
``tire-ride bag ...``.

``ride_bag record`` and ``ride_bag play`` are ROS nodes (options spelled as
in ``ros2 bag record`` / ``ros2 bag play``; ``--ros-args ...`` goes to
rclpy).  ``info``, ``analyze``, ``simulate``, ``estimate``, ``iri`` and ``reindex`` run
without ROS, and are also ``tire-ride bag info|analyze|simulate|estimate|iri|reindex``.

Bad input (a missing, truncated or corrupt bag, a missing metadata file,
an unknown type, a bad option value) exits with status 2 and one line
``<prog>: error: <file>: <problem>``, never a traceback.
"""
from __future__ import annotations

import argparse
import datetime
import math
import sys
from pathlib import Path

from ..cli.common import add_common, check_image_out, load_values, path_arg, print_json
from ..model.parameters import ParameterError
from .errors import BagError

__all__ = ['register', 'register_estimate', 'add_estimate_options', 'estimate_from_args', 'ride_bag_main',
           'build_ride_bag_parser']


# ---------------------------------------------------------------- info
def cmd_info(args):
    from .reader import bag_info, verify_bag
    info = bag_info(args.bag)
    if args.verify:
        info['verified'] = verify_bag(args.bag)
    if args.json:
        print_json(info)
        return 0
    start = info['start_ns'] * 1e-9
    end = info['end_ns'] * 1e-9

    def when(t):
        if t > 1e8:      # wall-clock epoch time
            return datetime.datetime.fromtimestamp(t).strftime('%b %d %Y %H:%M:%S.%f')[:-3] + f' ({t:.9f})'
        return f'{t:.9f} s (simulated)'

    size = info['size_bytes']
    unit = next(((size / 1024 ** k, u) for k, u in ((3, 'GiB'), (2, 'MiB'), (1, 'KiB')) if size >= 1024 ** k),
                (size, 'B'))
    lines = [
        f"Files:             {', '.join(f['path'] for f in info['files'])}",
        f'Bag size:          {unit[0]:.1f} {unit[1]}',
        f"Storage id:        {info['storage']}",
        f"Metadata version:  {info['version'] if info['version'] is not None else '(no metadata.yaml)'}"
        + (f"   (ROS distro: {info['ros_distro']})" if info['ros_distro'] else ''),
        f"Duration:          {info['duration_s']:.9f} s",
        f'Start:             {when(start)}' if info['message_count'] else 'Start:             -',
        f'End:               {when(end)}' if info['message_count'] else 'End:               -',
        f"Messages:          {info['message_count']}",
    ]
    width = max((len(t['name']) for t in info['topics']), default=0)
    twidth = max((len(t['type']) for t in info['topics']), default=0)
    for i, t in enumerate(info['topics']):
        head = 'Topic information: ' if i == 0 else ' ' * 19
        lines.append(f"{head}Topic: {t['name']:<{width}} | Type: {t['type']:<{twidth}} | "
                     f"Count: {t['count']:>8} | Serialization Format: {t['serialization_format']} | "
                     f"Definition: {t['definition']}")
    if not info['topics']:
        lines.append('Topic information: (none)')
    if args.verify:
        lines.append(f"Verified:          every message decodes ({sum(info['verified'].values())} messages)")
    print('\n'.join(lines))
    return 0


# ---------------------------------------------------------------- analyze
def cmd_analyze(args):
    from ..model.statistics import SIGNAL_UNITS, SIGNALS
    from .analyze import analyze_bag
    plot = check_image_out(args.plot, '--plot')
    if args.spectra and not args.json:
        raise ParameterError('--spectra', 'adds the spectra to the JSON output: give --json too')
    _, values = load_values(args, 'ride.yaml')
    if args.window is not None:
        from ..model.parameters import validate_value
        try:
            validate_value('spectral.window', args.window)
        except ParameterError as exc:     # under the option's name (it was refused as spectral.window)
            raise exc.renamed('--window', ' (as spectral.window)') from None
    a = analyze_bag(args.bag, values, topic=args.topic, window=args.window, end=args.end,
                    predict=not args.no_predict)
    if plot is not None:
        from ..figures.analysis import analysis_figure
        from ..figures.core import render
        try:
            render(analysis_figure(a), plot, dpi=90, size=(12, 2.2 * len(SIGNALS) + 0.6))
        except OSError as exc:
            raise BagError(plot, f'cannot write the plot: {exc.strerror or exc}') from None
    if args.json:
        d = a.as_dict()
        if not args.spectra:
            d['spectra'] = {s: {'averages': v['averages'], 'points': len(v['frequency'])}
                            for s, v in d['spectra'].items()}
        print_json(d)
        return 0
    lines = [f'{a.bag}: {a.topic}, {a.messages} messages, {a.averaging} window {a.window:g} s at {a.fs:g} Hz, '
             f'{a.sample_count} samples in the window ({a.t_first:.3f}, {a.t_last:.3f}] s, speed {a.speed:g} m/s']
    c = a.counters
    if any(c[k] for k in ('lost', 'dropped_nonfinite', 'dropped_backwards', 'dropped_malformed', 'resets')):
        lines.append(f"lost {c['lost']}, dropped {c['dropped_nonfinite']} non-finite, {c['dropped_backwards']} "
                     f"backwards and {c['dropped_malformed']} in malformed blocks; {c['resets']} restarts")
    if a.samples_lost or a.samples_bridged:
        lines.append(f'in the window: {a.samples_lost} samples lost, {a.samples_bridged} bridged over road gaps')
    hdr = f"{'signal':<7} {'unit':<6} {'mean square':>13} {'RMS':>12}"
    if a.prediction:
        hdr += f" {'predicted MS':>13} {'ratio':>7}"
    rep = a.node_report
    if rep:
        hdr += f" {'node report MS':>15}"
    if a.spectra:
        hdr += f" {'PSD peak Hz':>11}"
    lines.append(hdr)
    for s in SIGNALS:
        row = f'{s:<7} {SIGNAL_UNITS[s]:<6} {a.mean_squares[s]:>13.6g} {a.rms[s]:>12.6g}'
        if a.prediction:
            p = a.prediction[s]
            row += f' {p:>13.6g} {a.mean_squares[s] / p if p else math.nan:>7.3f}'
        if rep:
            row += f" {rep['mean_squares'].get(s, math.nan):>15.6g}"
        if a.spectra:
            f, p, _n = a.spectra[s]
            row += f' {f[1:][p[1:].argmax()] if len(f) > 1 else math.nan:>11.3g}'
        lines.append(row)
    if a.prediction:
        lines.append(f'prediction over {a.band_hz[0]:.4g}-{a.band_hz[1]:.4g} Hz at {a.speed:g} m/s')
    for speed, why in a.prediction_errors.items():
        lines.append(f'prediction for {speed:g} m/s failed: {why}')
    lines.append(f"comfort (ISO 2631-1 Wk): a_w {a.comfort['a_w']:.4g} m/s^2"
                 + (f" (predicted {a.comfort['a_w_predicted']:.4g})" if a.prediction else '')
                 + f"; {', '.join(a.comfort['comfort_reactions']) or '-'}")
    if rep:
        lines.append(f"node report stamped {rep['stamp']:.3f} s: the same window")
    if args.plot:
        lines.append(f'plot: {args.plot}')
    print('\n'.join(lines))
    return 0


# ---------------------------------------------------------------- simulate
def cmd_simulate(args):
    from .simulate import node_parameter, simulate_bag
    if args.params is None:
        raise BagError(None, '--params FILE is required (the suspension/tire of the what-if run)')
    path, values = load_values(args, 'ride.yaml')
    frame = node_parameter(path, 'hybrid_model_node', 'frame_id', 'base_link')
    contact = node_parameter(path, 'hybrid_model_node', 'contact_frame_id', 'tire_contact')
    sensor_frames = {'body': str(node_parameter(path, 'hybrid_model_node', 'imu_frame_id', 'imu_link')),
                     'hub': str(node_parameter(path, 'hybrid_model_node', 'hub_frame_id', 'hub_link'))}
    res = simulate_bag(args.road_bag, values, args.out, topic=args.topic, storage=args.storage,
                       distro=args.distro, frame_id=str(frame), contact_frame_id=str(contact),
                       sensor_frames=sensor_frames,
                       copy_road=args.copy_road, log=lambda m: print(f'warning: {m}', file=sys.stderr))
    if args.json:
        print_json(res.as_dict())
        return 0
    c = res.counters
    print(f'{res.out_bag}: {res.outputs} outputs per topic from {res.samples} road samples on {res.road_topic} '
          f'({res.simulated_s:.3f} s simulated in {res.wall_s:.2f} s, {res.real_time_factor:.1f}x real time); '
          f"{c['swaps']} model swaps, {res.refused_speeds} refused speeds, dropped "
          f"{c['dropped_nonfinite'] + c['dropped_backwards']}, {c['resets']} restarts")
    return 0


# ---------------------------------------------------------------- estimate
def add_estimate_options(p) -> None:
    """The options of the observer over a bag (``bag estimate``, ``estimate``, ``plot estimate``)."""
    p.add_argument('bag', help='bag with imu/data (and hub/imu or suspension/travel) and road/profile or odom')
    p.add_argument('--sensors', help='observer.sensors: body | body+hub | body+travel (default: --params)')
    p.add_argument('--lag', type=float, help='observer.lag s (default: --params)')
    p.add_argument('--speed-source', help='observer.speed_source: road | odom (default: --params)')
    p.add_argument('--warmup', type=float, default=5.0,
                   help='s left out of the comparison with the truth (the bias settles; default 5)')
    p.add_argument('--smooth', action='store_true',
                   help='also the fixed-interval (RTS) smoother over all the data (offline only; one speed)')


def estimate_from_args(args):
    """:func:`~ros2_tire_ride.bag.estimate.estimate_bag` of the options of :func:`add_estimate_options`, each
    checked against the parameter it overrides and refused under the option's name."""
    from ..model.parameters import validate_value
    from .estimate import estimate_bag
    _, values = load_values(args, 'ride.yaml')
    for opt, key, val in (('--sensors', 'observer.sensors', args.sensors), ('--lag', 'observer.lag', args.lag),
                          ('--speed-source', 'observer.speed_source', args.speed_source)):
        if val is not None:
            try:
                values[key] = validate_value(key, val)
            except ParameterError as exc:
                raise exc.renamed(opt) from None
    if not 0.0 <= args.warmup <= 3600.0:
        raise ParameterError('--warmup', f'{args.warmup!r} s is outside the allowed range [0, 3600] s')
    return estimate_bag(args.bag, values, warmup=args.warmup, smooth=args.smooth)


def cmd_estimate(args):
    from ..model.observer import accuracy_text
    plot = check_image_out(args.plot, '--plot')
    if args.series and not args.json:
        raise ParameterError('--series', 'adds the estimates to the JSON output: give --json too')
    res = estimate_from_args(args)
    if plot is not None:
        from ..figures.core import render
        from ..figures.estimate import estimate_figure
        try:
            render(estimate_figure(res), plot, dpi=90, size=(12, 6))
        except OSError as exc:
            raise BagError(plot, f'cannot write the plot: {exc.strerror or exc}') from None
    if args.json:
        print_json(res.as_dict(series=args.series))
        return 0
    c = res.counters
    t0, t1 = res.t_ns[0] * 1e-9, res.t_ns[-1] * 1e-9
    speeds = sorted({float(v) for v in res.speed})
    lines = [f"{res.bag}: observer on {'+'.join(res.sensors)} ({', '.join(res.topics[s] for s in res.sensors)}) "
             f"at {res.rate:g} Hz, lag {res.lag * 1e3:g} ms, speed from {res.topics['speed']} "
             f"({', '.join(f'{v:g}' for v in speeds)} m/s)",
             f"{res.t_ns.size} estimates ({t0:.3f} to {t1:.3f} s) from {c['instants']} instants in "
             f"{res.wall_s:.2f} s; {c['swaps']} design swaps, {c['refused_speeds']} refused speeds"]
    lost = res.lost
    lines.append('input lost: ' + ', '.join(f'{k} {v}' for k, v in lost.items()) if lost else 'no input lost')
    if res.truth is not None:
        lines.append(f'against the truth in the bag: {accuracy_text(res.truth)}')
    else:
        lines.append(f'no comparison with a truth: {res.truth_note}')
    rec = res.recorded
    if rec is not None:
        worst = ', '.join(f'{n} {d:.2g}' for n, d in rec['max_rel_diff'].items())
        lines.append(f"the live node's estimates ({rec['topic']}, {'+'.join(rec['sensors'])}): {rec['count']}, "
                     f"{rec['matched']} at the stamps above; largest difference of the RMS: {worst}")
    ts = res.truth_smoothed
    if ts is not None:
        lines.append(f'smoothed (RTS, all the data): {accuracy_text(ts)}')
    elif args.smooth:
        lines.append(f'smoothed: {res.smooth_note or "no comparison with a truth"}')
    for key, r in res.road.items():
        if 'error' in r:
            lines.append(f'estimated road ({key}): {r["error"]}')
            continue
        cls = f"ISO 8608 class {r['iso8608_class']} (G_d(n0) {r['gd_n0_m3']:.3g} m^3)" if r['iso8608_class'] \
            else f"no ISO 8608 class: {r['iso8608_error']}"
        lines.append(f"estimated road ({key}, {r['length_m']:.0f} m after the warm-up): IRI "
                     f"{r['iri_m_per_km']:.3f} m/km, {cls}")
    if args.plot:
        lines.append(f'plot: {args.plot}')
    print('\n'.join(lines))
    return 0


# ---------------------------------------------------------------- reindex
def cmd_reindex(args):
    from .reindex import reindex_bag, reindex_text
    summary = reindex_bag(args.bag)
    if args.json:
        print_json(summary)
    else:
        print(reindex_text(summary))
    return 0


# ---------------------------------------------------------------- parsers
def _add_info(p):
    p.add_argument('bag', help='bag directory (or a .mcap / .db3 file)')
    p.add_argument('--verify', action='store_true', help='decode every message (types, counts, corruption)')
    p.set_defaults(func=cmd_info)


def _add_analyze(p):
    p.add_argument('bag', help='bag with ride/state (RideState)')
    p.add_argument('--topic', help='RideState topic (default: the one ending in ride/state)')
    p.add_argument('--window', type=float, help='window s (default: spectral.window of --params)')
    p.add_argument('--end', type=float, help='the window ending at END s (default: at the last sample)')
    p.add_argument('--plot', type=path_arg, metavar='FILE.png',
                   help='write time histories and spectra (.png, .svg or .pdf)')
    p.add_argument('--no-predict', action='store_true', help='skip the frequency-domain prediction')
    p.add_argument('--spectra', action='store_true', help='with --json: include the full spectra')
    p.set_defaults(func=cmd_analyze)


def _add_simulate(p):
    p.add_argument('road_bag', help='bag with road/profile (RoadProfile)')
    p.add_argument('--out', required=True, type=path_arg, help='output bag directory (must not exist)')
    p.add_argument('--topic', help='RoadProfile topic (default: the one ending in road/profile)')
    p.add_argument('-s', '--storage', choices=('mcap', 'sqlite3'), default='mcap')
    p.add_argument('--distro', choices=('kilted', 'jazzy', 'rolling', 'iron', 'humble'), default=None,
                   help='reader to target: humble/iron write metadata version 8, the others 9 (default: the '
                        'distribution in use)')
    p.add_argument('--copy-road', action='store_true', help='copy the road topic into the output bag')
    p.set_defaults(func=cmd_simulate)


def _add_estimate(p):
    add_estimate_options(p)
    p.add_argument('--plot', type=path_arg, metavar='FILE.png',
                   help='write T_z_lp and the road, estimate +- 2 std and truth (.png, .svg or .pdf)')
    p.add_argument('--series', action='store_true', help='with --json: include every estimate')
    p.set_defaults(func=cmd_estimate)


def _add_iri(p):
    from ..cli.roughness import add_segment, cmd_bag_iri
    p.add_argument('bag', help='bag with road/profile (RoadProfile)')
    p.add_argument('--topic', help='RoadProfile topic (default: the one ending in road/profile)')
    add_segment(p)
    p.set_defaults(func=cmd_bag_iri)


def _add_reindex(p):
    p.add_argument('bag', help='bag directory (or one .mcap file: recovered in place, no metadata written)')
    p.set_defaults(func=cmd_reindex)


def _json_only(p):
    p.add_argument('--json', action='store_true', help='machine-readable output')
    return p


def _add_offline(sub):
    """``info``, ``analyze``, ``simulate``, ``estimate``, ``iri``, ``reindex``: the offline commands of both
    ``ride_bag`` and ``tire-ride bag``."""
    # info and reindex read no parameter: no --params (given, it was taken and never read)
    _add_info(_json_only(sub.add_parser('info', help='topics, types, counts, duration, storage')))
    _add_analyze(add_common(sub.add_parser('analyze', help="the spectral node's statistics offline",
                                           description=ANALYZE_DOC), 'ride.yaml'))
    _add_simulate(add_common(sub.add_parser('simulate', help='hybrid model over a recorded road',
                                            description=SIMULATE_DOC), 'ride.yaml', params_required=True))
    _add_estimate(add_common(sub.add_parser('estimate', help='the ride observer over recorded sensors, against '
                                            'the truth if the bag holds it', description=ESTIMATE_DOC),
                             'ride.yaml'))
    _add_iri(add_common(sub.add_parser('iri', help="IRI and ISO 8608 class of the road stream (the spectral "
                                       "node's road/roughness, offline)"), 'ride.yaml'))
    _add_reindex(_json_only(sub.add_parser('reindex', help='rebuild metadata.yaml and recover truncated MCAP '
                                           'files (a killed recording)', description=REINDEX_DOC)))


def register(sub):
    """``tire-ride bag info|analyze|simulate|estimate|iri|reindex`` (called by
    :func:`ros2_tire_ride.cli.build_parser`)."""
    bag = sub.add_parser('bag', help='rosbag2 tools: info, analyze, simulate, estimate, iri, reindex (offline)',
                         description='Offline rosbag2 tools (record and play: the ride_bag command).')
    _add_offline(bag.add_subparsers(dest='bag_command', required=True))


def register_estimate(sub):
    """``tire-ride estimate BAG``: the same command as ``tire-ride bag estimate`` (the virtual sensor offline,
    where a user looks for it first)."""
    _add_estimate(add_common(sub.add_parser('estimate', help='ride observer over a bag: contact force and road '
                                            'from its IMU (= bag estimate)', description=ESTIMATE_DOC),
                             'ride.yaml'))


ANALYZE_DOC = ("Mean squares, RMS, Welch spectra and ISO 2631-1 comfort of ride/state as the spectral-analysis node "
               "computes them (its window: the samples stamped in (END - spectral.window, END]), beside the "
               "frequency-domain prediction.  --params defaults to config/ride.yaml (the node suite's file).")
ESTIMATE_DOC = ("Run ride_observer_node's filter over the recorded sensors of BAG (observer.* of --params, or the "
                "options) and print what it estimates; against the truth when the bag holds ride/state (a bag of "
                "the node suite, or of `bag simulate` with sensors.imu).")
REINDEX_DOC = ("Rebuild metadata.yaml of BAG from its storage files, as `ros2 bag reindex` does.  A truncated MCAP "
               "file (a recorder killed before it finished the file) is read up to its first incomplete record; "
               "every complete chunk is kept in a new complete file in its place, the original stays beside it as "
               "<file>.truncated (as `mcap recover` does).  sqlite3 files keep what was committed.")
SIMULATE_DOC = ("Run the hybrid model over the road/profile of ROAD_BAG with the suspension and tire of --params "
                "(a what-if run) and write the hybrid-model node's outputs to --out.")


#: the longest duration an option takes (s): 115 days (a sleep, an int64 of ns and time_t all hold it)
MAX_DURATION_S = 1e7
#: the smallest split size (bytes): the recorder checks the file after each message, so a split below this
#: opened a file per message and fell behind the stream (one file per message at -b 1)
MIN_SPLIT_BYTES = 16384


def duration_s(text):
    """A duration option (s): a number in [0, MAX_DURATION_S]."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r} is not a number of seconds') from None
    if not (0 <= v <= MAX_DURATION_S):
        raise argparse.ArgumentTypeError(f'{text} s: allowed [0, {MAX_DURATION_S:g}] s')
    return v


def _custom_data(items):
    out = {}
    for item in items or ():
        if '=' not in item:
            raise BagError(None, f'--custom-data {item!r}: expected KEY=VALUE')
        k, v = item.split('=', 1)
        if not k.strip():
            raise BagError(None, f'--custom-data {item!r}: the KEY is empty')
        if k in out:                   # (the last was kept and the other dropped without a word)
            raise BagError(None, f'--custom-data: key {k!r} given twice ({k}={out[k]} and {item})')
        out[k] = v
    return out


#: play --wait-for-subscribers: the default longest wait (s)
WAIT_TIMEOUT_S = 30.0
#: --wait-for-publishers: most publishers of one topic waited for
MAX_PUBLISHERS = 1000


def _publisher_counts(items) -> dict:
    """``TOPIC[:N]`` items -> {topic: N} (N defaults to 1)."""
    out = {}
    for item in items:
        topic, sep, count = item.rpartition(':') if ':' in item else (item, '', '1')
        if not topic:
            raise BagError(None, f'--wait-for-publishers {item!r}: expected TOPIC or TOPIC:N')
        if not (count.isdigit() and 1 <= int(count) <= MAX_PUBLISHERS):
            raise BagError(None, f'--wait-for-publishers {item!r}: N must be a whole number in '
                           f'[1, {MAX_PUBLISHERS}]')
        if topic in out:
            raise BagError(None, f'--wait-for-publishers: {topic!r} given twice')
        out[topic] = int(count)
    return out


def build_ride_bag_parser():
    ap = argparse.ArgumentParser(prog='ride_bag', description='Record, play, inspect, analyse and simulate '
                                 'rosbag2 bags of the ros2_tire_ride suite.')
    sub = ap.add_subparsers(dest='command', required=True)

    p = sub.add_parser('record', help='record topics to a bag (a ROS node)')
    p.add_argument('topics_pos', nargs='*', metavar='TOPIC', help='topics (default: the suite\'s topics)')
    p.add_argument('--topics', nargs='+', default=[], metavar='TOPIC', help='topics to record')
    p.add_argument('-a', '--all', action='store_true', help='record every topic discovered')
    p.add_argument('--include-hidden-topics', action='store_true', help='with --all: hidden topics too')
    p.add_argument('-o', '--output', type=path_arg, help='bag directory (default: rosbag2_<date>)')
    p.add_argument('-s', '--storage', choices=('mcap', 'sqlite3'), default='mcap')
    p.add_argument('--distro', choices=('kilted', 'jazzy', 'rolling', 'iron', 'humble'), default=None,
                   help='reader to target: humble/iron write metadata version 8, the others 9 (default: the '
                        'distribution in use)')
    p.add_argument('--metadata-version', type=int, choices=(8, 9), help='override the metadata version')
    p.add_argument('-b', '--max-bag-size', type=int, default=0, help='split at this many bytes (0: never)')
    p.add_argument('-d', '--max-bag-duration', type=duration_s, default=0.0,
                   help='split after this many seconds of bag time (0: never)')
    p.add_argument('--duration', type=duration_s, default=0.0,
                   help='stop after this many wall seconds (0: until a signal)')
    p.add_argument('--max-total-size', type=int, default=0, help='stop after this many bytes of messages')
    p.add_argument('--use-sim-time', action='store_true', help='stamp messages with /clock')
    p.add_argument('--wait-for-publishers', nargs='+', default=[], metavar='TOPIC[:N]',
                   help='with --use-sim-time: join the lockstep only once each TOPIC has N publishers matched '
                        '(default 1), so the clock does not start before the recorder knows every node')
    p.add_argument('--node-name', default='ride_bag_recorder')
    p.add_argument('--qos-depth', type=int, default=10000,
                   help='subscription depth (>= 100): messages held while the recorder is busy')
    p.add_argument('--custom-data', nargs='*', metavar='KEY=VALUE', help='custom_data of the metadata')
    p.set_defaults(func=cmd_record)

    p = sub.add_parser('play', help='publish a bag with its recorded timing (a ROS node)')
    p.add_argument('bag')
    p.add_argument('-r', '--rate', type=float, default=1.0, help='rate factor')
    p.add_argument('-l', '--loop', action='store_true')
    p.add_argument('--clock', type=float, nargs='?', const=40.0, default=0.0, metavar='HZ',
                   help='publish /clock at HZ (default 40) with the bag time')
    p.add_argument('--topics', nargs='+', metavar='TOPIC', help='play only these topics')
    p.add_argument('-m', '--remap', nargs='+', metavar='OLD:=NEW', help='publish topic OLD as NEW')
    p.add_argument('--delay', type=duration_s, default=0.0, help='sleep before playing, s')
    p.add_argument('--start-offset', type=duration_s, default=0.0, help='skip the first seconds of the bag')
    p.add_argument('--wait-for-subscribers', type=int, nargs='?', const=1, default=0, metavar='N',
                   help='start when every played topic has N subscribers (default 1)')
    p.add_argument('--wait-timeout', type=duration_s, default=None,
                   help=f'longest wait for --wait-for-subscribers, s (default {WAIT_TIMEOUT_S:g}; then play '
                        'anyway, with a warning)')
    p.add_argument('--lockstep', type=int, default=0, metavar='N',
                   help='with --clock: wait for N consumers on /lockstep and never run more than '
                        '--lockstep-lead ahead of the slowest (lossless on any machine; -r is then an upper '
                        'bound, -r 0 as fast as they allow)')
    p.add_argument('--lockstep-lead', type=float, default=0.2, help='s of bag time (default 0.2)')
    p.add_argument('--lockstep-timeout', type=float, default=20.0,
                   help='s of wall time a consumer may stall before it is left behind (default 20)')
    p.add_argument('--node-name', default='ride_bag_player')
    p.set_defaults(func=cmd_play)

    _add_offline(sub)
    return ap


def cmd_record(args):
    from .recorder import run_record
    args.topics = list(args.topics_pos) + list(args.topics)
    if args.topics and args.all:
        raise BagError(None, 'give topics or --all, not both')
    if args.include_hidden_topics and not args.all:
        raise BagError(None, '--include-hidden-topics applies to --all only (named topics are recorded '
                       'hidden or not)')
    args.wait_for_publishers = _publisher_counts(args.wait_for_publishers)
    if args.wait_for_publishers and not args.use_sim_time:
        raise BagError(None, '--wait-for-publishers needs --use-sim-time: it holds the recorder out of the '
                       "lockstep, and only a simulated clock's source waits for the recorder")
    if args.qos_depth < 100:
        raise BagError(None, f'--qos-depth {args.qos_depth} is below 100 (bursts would be lost)')
    if args.max_bag_size != 0 and not MIN_SPLIT_BYTES <= args.max_bag_size:
        raise BagError(None, f'--max-bag-size {args.max_bag_size}: allowed 0 (never split) or at least '
                       f'{MIN_SPLIT_BYTES} bytes')
    if args.max_total_size < 0:
        raise BagError(None, f'--max-total-size {args.max_total_size}: allowed 0 (no limit) or more bytes')
    _check_node_name(args.node_name)
    if args.output is None:
        args.output = Path(datetime.datetime.now().strftime('rosbag2_%Y_%m_%d-%H_%M_%S'))
    if args.output.exists():
        raise BagError(args.output, 'exists already; choose a new output directory')
    args.custom_data = _custom_data(args.custom_data)
    return run_record(args, args.ros_args)


def _check_node_name(name):
    """Refuse a --node-name rclpy would refuse, before anything is created (it raised a traceback and left
    the output directory behind)."""
    from rclpy.exceptions import InvalidNodeNameException
    from rclpy.validate_node_name import validate_node_name
    try:
        validate_node_name(name)
    except InvalidNodeNameException as exc:
        raise BagError(None, f'--node-name {name!r}: not a valid ROS node name ({str(exc).splitlines()[0]})') \
            from None


def cmd_play(args):
    from .player import run_play
    _check_node_name(args.node_name)
    if args.wait_timeout is not None and not args.wait_for_subscribers:
        raise BagError(None, '--wait-timeout applies to --wait-for-subscribers only (nothing is waited for)')
    args.wait_timeout = WAIT_TIMEOUT_S if args.wait_timeout is None else args.wait_timeout
    return run_play(args, args.ros_args)


def _split_ros_args(argv):
    """(own args, rclpy args): ``--ros-args ... [--]`` goes to rclpy, the rest to argparse."""
    own, ros = [], []
    i = 0
    while i < len(argv):
        if argv[i] == '--ros-args':
            j = i + 1
            while j < len(argv) and argv[j] not in ('--', '--ros-args'):
                j += 1
            ros += argv[i:j]
            i = j + 1 if j < len(argv) and argv[j] == '--' else j
            continue
        own.append(argv[i])
        i += 1
    return own, ros


def ride_bag_main(argv=None) -> int:
    """Entry point of the ``ride_bag`` console script."""
    argv = list(sys.argv[1:] if argv is None else argv)
    own, ros = _split_ros_args(argv)
    args = build_ride_bag_parser().parse_args(own)
    args.ros_args = ['ride_bag'] + ros
    try:
        rc = args.func(args)
    except (BagError, ParameterError) as exc:
        print(f'ride_bag {args.command}: error: {exc}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:
        from ..cli import closed_pipe
        return closed_pipe()
    return int(rc or 0)


if __name__ == '__main__':
    raise SystemExit(ride_bag_main())
