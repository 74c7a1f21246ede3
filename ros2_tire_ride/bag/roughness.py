"""``tire-ride bag iri``: the roughness of a recorded road stream, as the spectral node computes it live.

The ``road/profile`` blocks of a bag (distance and elevation of every sample,
in bag order) form the profile; like the node's
:class:`~ros2_tire_ride.model.roughness.RoughnessAccumulator`, it is resampled
on ``x0 + j dx`` (25 mm) and evaluated by
:func:`~ros2_tire_ride.model.roughness.profile_roughness`, so its segments are
the ``road/roughness`` messages of the run.  A distance that goes back (the
publisher restarted or the road was replaced) or jumps forward by more than
``MAX_STEP_M`` (a hole in the data) starts a new drive, as it restarts the
node's roughness; each drive is reported on its own.
"""
from __future__ import annotations

import numpy as np

from ..model.integrator import block_fault
from ..model.roughness import DEFAULT_RESAMPLE_DX, INIT_LENGTH, drive_starts, profile_finite, profile_roughness
from .errors import BagError
from .reader import BagReader
from .typestore import ROAD_TOPIC, ROAD_TYPE

__all__ = ['road_drives', 'bag_roughness']


def road_drives(bag: BagReader, topic: str | None = None):
    """(topic, [(x, z), ...]): the finite samples of the bag's RoadProfile blocks, split where the
    distance goes back or jumps a hole (:func:`~ros2_tire_ride.model.roughness.drive_starts`); as in the
    node, malformed blocks (``block_fault``), non-finite samples, blocks whose sums overflow and samples
    that do not move on (standing still) are left out."""
    name = bag.find_topic(ROAD_TYPE, topic, suffix=ROAD_TOPIC)
    drives, xs, zs, last = [], [], [], -np.inf

    def close():
        if xs:
            drives.append((np.concatenate(xs), np.concatenate(zs)))
        xs.clear()
        zs.clear()

    for _, msg in bag.read(name):
        x = np.asarray(msg.distance, float)
        z = np.asarray(msg.elevation, float)
        if block_fault(msg.sample_period, z.size, len(msg.elevation_rate), x.size, need_distance=True):
            continue                                 # as the node: a malformed block refused whole
        ok = np.isfinite(x) & np.isfinite(z)
        x, z = x[ok], z[ok]
        if x.size and not profile_finite(x, z):
            continue                                 # finite values whose arithmetic overflows: as the node
        starts = set(drive_starts(x, None if last == -np.inf else last, msg.speed * msg.sample_period).tolist())
        cuts = sorted({0, x.size, *starts})
        for a, b in zip(cuts[:-1], cuts[1:]):
            if a in starts:
                close()                              # a new drive
                last = -np.inf
            xp, zp = x[a:b], z[a:b]
            keep = xp > np.concatenate([[last], xp[:-1]])            # standing still: the sample is skipped
            if keep.any():
                xs.append(xp[keep])
                zs.append(zp[keep])
                last = float(xp[keep][-1])
    close()
    return name, drives


def bag_roughness(path, segment_m: float = 100.0, topic: str | None = None, dx: float = DEFAULT_RESAMPLE_DX):
    """{topic, drives: [profile_roughness of each drive]} of a bag's road stream."""
    with BagReader(path) as bag:
        name, drives = road_drives(bag, topic)
    if not drives:
        raise BagError(path, f'{name}: no finite road samples')
    out = []
    for x, z in drives:
        if x.size < 2 or x[-1] - x[0] < INIT_LENGTH:     # as the node's meter: no IRI of a drive that short
            continue
        try:
            out.append(profile_roughness(x, z, segment_m, resample_dx=dx, force_resample=True))
        except ValueError as exc:
            raise BagError(path, f'{name}: {exc}') from None
    if not out:
        raise BagError(path, f'{name}: no drive of at least {INIT_LENGTH:g} m (the IRI starts the golden car on '
                       f'its first {INIT_LENGTH:g} m); the longest is '
                       f'{max(float(x[-1] - x[0]) if x.size else 0.0 for x, _ in drives):.3g} m')
    return {'topic': name, 'drives': out}
