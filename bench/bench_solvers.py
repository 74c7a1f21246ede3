"""Eigen-solver speed of the exact (ch. 5) and finite-element (sec. 4.3) solutions (issue 3).

    python -m bench.bench_solvers [--repeat N] [--elements N] [--cpu K]

Not a test: it times, for the thesis vehicle (k = 18000 N/m, m_s = 200 kg,
m_w = 30 kg) at omega_bar = 0 and 100 rad/s, the solvers the CLI uses and a
baseline for each measured in the same run, and prints the ratio and the
issue's goals:

* exact, all modes below 1320 rad/s: Galerkin-seeded refinement
  (``seeds='galerkin'``, what ``tire-ride modes --method exact`` runs) against
  the full adaptive scan of the normalised smallest singular value (the
  fallback that proves nothing was missed).  Goal: under 2 s per speed.
* FEM, first 11 modes at ``--elements`` (144): sparse LU + ARPACK shift-invert
  (``n_modes=11``) against the dense solve of all 3N + 1 modes (``eigh`` at
  rest, ``eig`` of the linearised gyroscopic pencil at speed).  Goal: N = 144
  under 2 s.
* Galerkin n = 40 (dense ``eig``), for scale.

Each line also checks that the fast path and its baseline agree (largest
relative difference of the first 11 frequencies).  Timings are the best of
``--repeat`` runs; BLAS is limited to one thread and the process pinned to
one CPU, as in ``bench_integrator``.
"""
from __future__ import annotations

import os

for _var in ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS'):
    os.environ[_var] = '1'

import argparse  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from ros2_tire_ride.model import exact, fem, galerkin  # noqa: E402
from ros2_tire_ride.model.parameters import HybridParameters, TireParameters, VehicleParameters  # noqa: E402

GOAL_S = 2.0          # issue 3: exact (11 modes below 1320 rad/s) and FEM N = 144, each under 2 s


def thesis_params(omega_bar: float) -> HybridParameters:
    return HybridParameters(TireParameters(eta=0.0), VehicleParameters(m_s=200.0, m_w=30.0, k=18000.0, c=0.0),
                            omega_bar)


def best_of(repeat: int, fn):
    """(best wall time s, result of the last call)."""
    best, out = float('inf'), None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def rows(repeat: int, elements: int):
    out = []
    for ob in (0.0, 100.0):
        p = thesis_params(ob)
        t_fast, w_fast = best_of(repeat, lambda: exact.natural_frequencies(p, seeds='galerkin'))
        t_scan, w_scan = best_of(1, lambda: exact.natural_frequencies(p))
        out.append(('exact, 11 modes < 1320 rad/s', ob, 'Galerkin seeds', t_fast, 'full scan', t_scan,
                    np.max(np.abs(w_fast / w_scan - 1))))
        t_fast, w_fast = best_of(repeat, lambda: fem.natural_frequencies(p, elements, 11))
        t_dense, w_dense = best_of(1, lambda: fem.natural_frequencies(p, elements)[:11])
        out.append((f'FEM N = {elements}, first 11', ob, 'sparse shift-invert', t_fast, 'dense, all modes', t_dense,
                    np.max(np.abs(w_fast / w_dense - 1))))
        t_g, _ = best_of(repeat, lambda: galerkin.natural_frequencies(p, 40))
        out.append(('Galerkin n = 40, all modes', ob, 'dense eig', t_g, '-', float('nan'), float('nan')))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='python -m bench.bench_solvers', description=__doc__.split('\n\n')[0])
    ap.add_argument('--repeat', type=int, default=3, help='timings are the best of N runs (default 3)')
    ap.add_argument('--elements', type=int, default=144, help='finite elements N (default 144)')
    ap.add_argument('--cpu', type=int, default=None, help='pin to this CPU (default: the last one)')
    a = ap.parse_args(argv)
    cpu = max(os.sched_getaffinity(0)) if a.cpu is None else a.cpu
    os.sched_setaffinity(0, {cpu})
    print(f'# bench_solvers: thesis vehicle, one thread on CPU {cpu}, best of {a.repeat}; '
          'load average (1, 5, 15 min): ' + ', '.join(f'{x:.2f}' for x in os.getloadavg()))
    table = rows(a.repeat, a.elements)
    print(f'{"solver":32s} {"omega_bar":>9s}  {"fast path":20s} {"s":>7s}  {"baseline":17s} {"s":>7s} '
          f'{"x faster":>8s}  {"max rel diff":>12s}')
    goals = []
    for name, ob, fast, t_fast, base, t_base, diff in table:
        ratio = t_base / t_fast if np.isfinite(t_base) else float('nan')
        print(f'{name:32s} {ob:9g}  {fast:20s} {t_fast:7.3f}  {base:17s} {t_base:7.3f} {ratio:8.1f}  {diff:12.1e}')
        if not name.startswith('Galerkin'):
            goals.append((name, ob, t_fast))
    for name, ob, t in goals:
        print(f'goal: {name} at omega_bar = {ob:g} under {GOAL_S:g} s: {t:.3f} s -> '
              f'{"met" if t < GOAL_S else "MISSED"}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
