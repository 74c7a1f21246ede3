"""``tire-ride demo``: the node suite in lockstep, measured beside predicted (:mod:`ros2_tire_ride.launcher`)."""
from __future__ import annotations

import math
from pathlib import Path

from ..model.parameters import ParameterError, check_rates, hybrid_from_flat, load_parameter_file, validate_value
from .common import add_common, config_dir, float_in_range

__all__ = ['register']

#: longest drive of the demo, s (it keeps the estimates and the truth of the whole drive in memory)
MAX_DURATION_S = 3600.0


def cmd_demo(args):
    from ..launcher import run_demo
    duration = float_in_range(args.duration, '--duration', 0.0, MAX_DURATION_S)
    clock_rate = float_in_range(args.clock_rate, '--clock-rate', 0.0, 1000.0, allow_lo=True)
    params = args.params or config_dir() / 'ride.yaml'
    values = load_parameter_file(params)
    check_rates(values)                # before any node starts (the observer exited 2 on its own, the demo 1)
    if args.speed_change is not None:
        if not (math.isfinite(args.speed_change) and args.speed_change > 0):
            raise ParameterError('--speed-change', f'{args.speed_change!r} must be a speed > 0 m/s')
        try:                           # the road publisher refused 500 m/s, and the demo said it was set
            validate_value('speed', args.speed_change)
            hybrid_from_flat(values, speed=args.speed_change)
        except ParameterError as exc:
            raise exc.renamed('--speed-change', f' (as {exc.name})') from None
    record = None
    if args.record is not None:
        record = Path(args.record)
        if record.exists():
            raise ParameterError('--record', f'{record} exists already; the bag needs a new directory')
        if not record.absolute().parent.is_dir():
            raise ParameterError('--record', f'{record}: no directory {record.absolute().parent} to create it in')
    return run_demo(params_file=params, duration=duration,
                    clock_rate=clock_rate, speed_change=args.speed_change, record=record)


def register(sub):
    p = add_common(sub.add_parser('demo', help='run the node suite over DDS: measured vs predicted, estimated vs '
                                  'true'), 'ride.yaml')
    p.add_argument('--duration', type=float, default=60.0,
                   help=f'simulated seconds to drive, (0, {MAX_DURATION_S:g}] (default 60)')
    p.add_argument('--clock-rate', type=float, default=0.0,
                   help='most simulated seconds per wall second (0: as fast as the nodes allow, in lockstep)')
    p.add_argument('--speed-change', type=float, default=None, help='new speed (m/s) half way through')
    p.add_argument('--record', metavar='DIR', default=None,
                   help='also record the suite to the bag DIR (new): ride_bag record, a lockstep consumer; '
                   'tire-ride plot estimate DIR draws the live estimates beside the truth')
    p.set_defaults(func=cmd_demo)
