"""What every command of ``tire-ride`` and ``ride_bag`` shares: the options ``--params``,
``--strict`` and ``--json``, reading the parameter file, JSON output, number checks.

Every refusal is a :class:`~ros2_tire_ride.model.parameters.ParameterError`
naming the option and its allowed range; :func:`ros2_tire_ride.cli.main`
turns it into one line on stderr and exit status 2.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

from ..model.parameters import SPECS, ParameterError, hybrid_from_flat, read_parameter_file

__all__ = ['config_dir', 'add_common', 'load_values', 'load_params', 'to_jsonable', 'print_json', 'emit',
           'int_in_range', 'float_in_range', 'float_list', 'omega_bar_in_range', 'check_image_out']

PACKAGE_ROOT = Path(__file__).resolve().parent.parent

#: parameters only the road publisher's drive reads (simulated clock, lockstep): an offline
#: command does not use them, so a file without them is not worth a note
DRIVE_ONLY = frozenset({'publish_clock', 'clock_rate', 'publish_period', 'wait_for_subscribers',
                        'lockstep.consumers', 'lockstep.lead', 'lockstep.timeout', 'end_time'})


def config_dir() -> Path:
    """``config/`` of the source tree, or ``share/ros2_tire_ride/config`` of an install."""
    src = PACKAGE_ROOT.parent / 'config'
    if src.is_dir():
        return src
    try:
        from ament_index_python.packages import get_package_share_directory
        return Path(get_package_share_directory('ros2_tire_ride')) / 'config'
    except Exception:  # pragma: no cover - no ament index
        return Path(sys.prefix) / 'share' / 'ros2_tire_ride' / 'config'


def path_arg(text: str) -> Path:
    """A path option: an empty one is refused (``Path('')`` is '.', and the errors named '.')."""
    if not str(text).strip():
        raise argparse.ArgumentTypeError('an empty path; give a file or directory name')
    return Path(text)


def add_common(p, default_file: str = 'thesis.yaml', params_required: bool = False):
    """Add ``--params``, ``--strict`` and ``--json`` to the parser ``p`` (returned)."""
    p.set_defaults(params_default=default_file)
    if params_required:                 # checked by the command, which says why it is needed
        p.add_argument('--params', type=path_arg, help='parameter YAML (required)')
    else:
        p.add_argument('--params', type=path_arg, help=f'parameter YAML (default: config/{default_file})')
    p.add_argument('--strict', action='store_true',
                   help='refuse a parameter file that leaves a parameter to its default')
    p.add_argument('--json', action='store_true', help='machine-readable output')
    return p


def load_values(args, default_file: str | None = None) -> tuple[Path, dict]:
    """(path, flat schema values) of ``--params`` (default ``config/<default_file>``).

    Parameters the file leaves out take their documented defaults, said once
    on stderr (an error with ``--strict``); the drive-only parameters
    (:data:`DRIVE_ONLY`) are left out of that note.
    """
    default_file = default_file or getattr(args, 'params_default', 'thesis.yaml')
    path = Path(args.params) if getattr(args, 'params', None) else config_dir() / default_file
    names = [n for n in SPECS if n not in DRIVE_ONLY]
    pf = read_parameter_file(path, strict=getattr(args, 'strict', False), names=names)
    note = pf.default_note(names)
    if note:
        print(f'note: {note}', file=sys.stderr)
    return path, pf.values


def load_params(args, omega_bar: float | None = None):
    """(values, HybridParameters) of ``--params``, at ``omega_bar`` (rad/s) if given."""
    _, values = load_values(args)
    p = hybrid_from_flat(values)
    if omega_bar is not None:
        p = p.with_omega_bar(omega_bar)
    return values, p


# ---------------------------------------------------------------- JSON

def to_jsonable(o):
    """A JSON-ready copy: numpy -> Python, complex -> [re, im], nan/inf -> None, tuples -> lists,
    paths -> str."""
    if isinstance(o, dict):
        return {str(k): to_jsonable(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [to_jsonable(v) for v in o]
    if isinstance(o, np.ndarray):
        if np.iscomplexobj(o):
            return [[float(v.real), float(v.imag)] for v in o.ravel()]
        return to_jsonable(o.tolist())
    if isinstance(o, (complex, np.complexfloating)):
        return [float(o.real), float(o.imag)]
    if isinstance(o, (bool, np.bool_)):
        return bool(o)
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (float, np.floating)):
        v = float(o)
        return v if math.isfinite(v) else None
    if isinstance(o, Path):
        return str(o)
    return o


def print_json(data) -> None:
    print(json.dumps(to_jsonable(data)))


def emit(args, data: dict, text: str) -> None:
    """``data`` as one JSON line with ``--json``, else ``text``."""
    if getattr(args, 'json', False):
        print_json(data)
    else:
        print(text)


# ---------------------------------------------------------------- numbers

def only_for(args, flag: str, applies: bool, where: str, default, here: str = ''):
    """The value of option ``flag`` (attribute of ``args``, None when not given) that applies ``where`` only:
    refused by name when given where it does not apply (``here``; it was ignored), else its value or
    ``default``."""
    value = getattr(args, flag.lstrip('-').replace('-', '_'))
    if value is not None and not applies:
        raise ParameterError(flag, f'applies to {where} only' + (f', not {here}' if here else ''))
    return default if value is None else value


def int_in_range(value, name: str, lo: int, hi: int) -> int:
    """``value`` as an int, or ParameterError naming ``name`` if outside [lo, hi]."""
    if value is None or not lo <= int(value) <= hi:
        raise ParameterError(name, f'{value!r} is outside the allowed range [{lo}, {hi}]')
    return int(value)


def float_in_range(value, name: str, lo: float, hi: float, allow_lo: bool = False) -> float:
    """``value`` as a finite float in (lo, hi] (``allow_lo``: [lo, hi]), or ParameterError naming ``name``."""
    v = float(value)
    ok = math.isfinite(v) and (v >= lo if allow_lo else v > lo) and v <= hi
    if not ok:
        left = '[' if allow_lo else '('
        raise ParameterError(name, f'{value!r} is outside the allowed range {left}{lo:g}, {hi:g}]')
    return v


def float_list(text: str, name: str) -> list[float]:
    """A comma-separated list of numbers (at least one; an empty item is refused, as --events does: '1,,2'
    was read as 1,2)."""
    items = [x.strip() for x in str(text).split(',')]
    if not any(items):
        raise ParameterError(name, 'need at least one value')
    for k, x in enumerate(items, 1):
        if not x:
            raise ParameterError(name, f'{text!r}: item {k} is empty')
    try:
        return [float(x) for x in items]
    except ValueError:
        raise ParameterError(name, f'{text!r} is not a comma-separated list of numbers') from None


def omega_bar_in_range(p, ob, name: str) -> float:
    """``ob`` (rad/s) in [0, the ring's critical speed) of ``p``'s tire (eq. 2.2)."""
    ob = float(ob)
    crit = p.tire.critical_omega_bar
    if not math.isfinite(ob) or ob < 0 or ob >= crit:
        raise ParameterError(name, f'{ob!r} rad/s is outside the allowed range [0, {crit:.6g}) rad/s '
                             '(ring critical speed sqrt(E/rho)/a, eq. 2.2)')
    return ob


def check_image_out(out, name: str = '--out', suffixes=('.png', '.svg', '.pdf')) -> Path | None:
    """The image file ``out`` (None stays None): a known suffix, not a directory, in an existing directory."""
    if out is None:
        return None
    out = Path(out)
    if out.suffix.lower() not in suffixes:
        raise ParameterError(name, f'{str(out)!r}: the file name must end in {", ".join(suffixes[:-1])}'
                             + (f' or {suffixes[-1]}' if len(suffixes) > 1 else suffixes[0]))
    if out.is_dir():
        raise ParameterError(name, f'{str(out)!r} is a directory')
    parent = out.parent if str(out.parent) else Path('.')
    if not parent.is_dir():
        raise ParameterError(name, f'directory {str(parent)!r} does not exist')
    return out
