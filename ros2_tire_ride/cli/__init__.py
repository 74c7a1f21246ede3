"""``tire-ride``: the command of ros2_tire_ride (no ROS needed except for ``demo``).

Subcommands, by group (each takes ``--params FILE``, ``--strict`` and ``--json``):

    ring      center-fixed ring frequencies, Tables 2.1-2.3 (ch. 2)           cli/modes.py
    modes     natural frequencies / damped eigenvalues of the hybrid model (ch. 4-6)
    compare   exact vs Galerkin vs FEM frequencies (Fig. 5.3)
    shapes    mode shapes U, V, Z_u, X_u, Z_s (Figs. 5.4-5.13)
    response  random-road mean squares, hybrid or 2-DOF (sec. 6.3, Table 6.2)  cli/response.py
    weighting ISO 2631-1 frequency weighting magnitudes
    report    every thesis table beside this package's value                  cli/report.py
    comfort   ISO 2631-1 ride comfort of the model over a road                cli/comfort.py
    road      a road's elevation, PSD and ISO 8608 class
    iri       IRI (ASTM E1926) per segment and ISO 8608 class of a road       cli/roughness.py
    plot      the thesis figures as PNG/SVG/PDF or JSON; a bag's estimates    cli/plot.py
    estimate  the ride observer over a bag's sensors (= bag estimate)         bag/cli.py
    bag       rosbag2 tools offline: info, analyze, simulate, estimate, iri, reindex
    demo      the node suite over DDS: measured vs predicted, estimated vs true cli/demo.py

Bad input exits with status 2 and one line naming the option or parameter
and its allowed range.
"""
from __future__ import annotations

import argparse
import sys

from ..model.parameters import ParameterError

__all__ = ['build_parser', 'main']


def build_parser() -> argparse.ArgumentParser:
    from ..bag import cli as bag
    from . import comfort, demo, modes, plot, report, response, roughness
    ap = argparse.ArgumentParser(prog='tire-ride', description=__doc__.split('\n')[0])
    sub = ap.add_subparsers(dest='command', required=True)
    for group in (modes, response, report, comfort, roughness, plot):
        group.register(sub)
    bag.register_estimate(sub)
    bag.register(sub)
    demo.register(sub)
    return ap


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        rc = args.func(args)
    except ParameterError as exc:
        print(f'tire-ride {args.command}: error: {exc}', file=sys.stderr)
        return 2
    except BrokenPipeError:
        return closed_pipe()
    return int(rc or 0)


def closed_pipe() -> int:
    """The reader of the output went away (``| head``): end quietly with the status of a command killed by
    SIGPIPE (128 + 13), stdout pointed at /dev/null so that the interpreter's last flush does not raise."""
    import os
    os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    return 141


if __name__ == '__main__':
    raise SystemExit(main())
