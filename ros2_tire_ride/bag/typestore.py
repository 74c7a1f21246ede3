"""Message types for the bag tools: the suite's topics and a rosbags typestore that knows them.

The standard types come from rosbags' ROS 2 Kilted store
(``Stores.ROS2_KILTED``); the suite's own types (``ros2_tire_ride_msgs``)
are parsed from their ``.msg`` files, found in ``msg_defs/msg`` beside the
package source or, in an install, in ``share/ros2_tire_ride_msgs/msg``.
A bag that carries its own message definitions (rosbag2 >= Iron, and every
bag this suite writes) is decoded with those: they describe its bytes.

This module never imports rclpy: the offline tools run without ROS.
"""
from __future__ import annotations

import functools
import sys
from pathlib import Path

from rosbags.interfaces import MessageDefinitionFormat
from rosbags.typesys import Stores, get_types_from_idl, get_types_from_msg, get_typestore

from .errors import BagError

__all__ = ['MSG_PACKAGE', 'SUITE_TOPICS', 'STREAM_TOPICS', 'ROAD_TOPIC', 'FORCE_TOPIC', 'ACCEL_TOPIC',
           'STATE_TOPIC', 'STATS_TOPIC', 'SPECTRUM_TOPIC', 'ROUGHNESS_TOPIC', 'ROAD_TYPE', 'STATE_TYPE',
           'STATS_TYPE', 'SPECTRUM_TYPE', 'ROUGHNESS_TYPE', 'WRENCH_TYPE', 'ACCEL_TYPE', 'CLOCK_TYPE',
           'IMU_TYPE', 'JOINT_STATE_TYPE', 'ESTIMATE_TYPE', 'ODOM_TYPE', 'IMU_TOPIC', 'HUB_IMU_TOPIC', 'TRAVEL_TOPIC',
           'ESTIMATE_TOPIC', 'ESTIMATED_FORCE_TOPIC', 'ESTIMATED_ROAD_TOPIC', 'field_types',
           'msg_defs_dir', 'custom_types', 'suite_typestore', 'bag_typestore']

MSG_PACKAGE = 'ros2_tire_ride_msgs'

# Topic names shared with the nodes (ros2_tire_ride.topics, no rclpy needed).
from ..topics import (  # noqa: E402,F401
    ACCEL_TOPIC,
    COMFORT_TOPIC,
    ESTIMATE_TOPIC,
    ESTIMATED_FORCE_TOPIC,
    ESTIMATED_ROAD_TOPIC,
    FORCE_TOPIC,
    HUB_IMU_TOPIC,
    IMU_TOPIC,
    ODOM_TOPIC,
    ROAD_TOPIC,
    ROUGHNESS_TOPIC,
    SPECTRUM_TOPIC,
    STATE_TOPIC,
    STATS_TOPIC,
    TRAVEL_TOPIC,
)

ROAD_TYPE = f'{MSG_PACKAGE}/msg/RoadProfile'
STATE_TYPE = f'{MSG_PACKAGE}/msg/RideState'
STATS_TYPE = f'{MSG_PACKAGE}/msg/RideStatistics'
SPECTRUM_TYPE = f'{MSG_PACKAGE}/msg/Spectrum'
COMFORT_TYPE = f'{MSG_PACKAGE}/msg/RideComfort'
ROUGHNESS_TYPE = f'{MSG_PACKAGE}/msg/RoadRoughness'
ESTIMATE_TYPE = f'{MSG_PACKAGE}/msg/RideEstimate'
IMU_TYPE = 'sensor_msgs/msg/Imu'
JOINT_STATE_TYPE = 'sensor_msgs/msg/JointState'
ODOM_TYPE = 'nav_msgs/msg/Odometry'
WRENCH_TYPE = 'geometry_msgs/msg/WrenchStamped'
ACCEL_TYPE = 'geometry_msgs/msg/AccelStamped'
CLOCK_TYPE = 'rosgraph_msgs/msg/Clock'
DIAGNOSTICS_TYPE = 'diagnostic_msgs/msg/DiagnosticArray'

#: Every topic of the node suite and its type (what ``ride_bag record`` records by default).
SUITE_TOPICS = {
    ROAD_TOPIC: ROAD_TYPE,
    FORCE_TOPIC: WRENCH_TYPE,
    ACCEL_TOPIC: ACCEL_TYPE,
    STATE_TOPIC: STATE_TYPE,
    STATS_TOPIC: STATS_TYPE,
    SPECTRUM_TOPIC: SPECTRUM_TYPE,
    COMFORT_TOPIC: COMFORT_TYPE,
    ROUGHNESS_TOPIC: ROUGHNESS_TYPE,
    IMU_TOPIC: IMU_TYPE,
    HUB_IMU_TOPIC: IMU_TYPE,
    TRAVEL_TOPIC: JOINT_STATE_TYPE,
    ESTIMATE_TOPIC: ESTIMATE_TYPE,
    ESTIMATED_FORCE_TOPIC: WRENCH_TYPE,
    ESTIMATED_ROAD_TOPIC: ROAD_TYPE,
    ODOM_TOPIC: ODOM_TYPE,
    '/clock': CLOCK_TYPE,
    '/diagnostics': DIAGNOSTICS_TYPE,
}
#: The high-rate streams (published with the nodes' STREAM_QOS: reliable, keep-last 1000).
STREAM_TOPICS = (ROAD_TOPIC, FORCE_TOPIC, ACCEL_TOPIC, STATE_TOPIC, IMU_TOPIC, HUB_IMU_TOPIC, TRAVEL_TOPIC,
                 ESTIMATE_TOPIC, ESTIMATED_FORCE_TOPIC, ESTIMATED_ROAD_TOPIC)


def msg_defs_dir() -> Path:
    """Directory holding the suite's ``*.msg`` files (source tree first, then the install)."""
    src = Path(__file__).resolve().parents[2] / 'msg_defs' / 'msg'
    if src.is_dir() and any(src.glob('*.msg')):
        return src
    candidates = []
    try:
        from ament_index_python.packages import get_package_share_directory
        candidates.append(Path(get_package_share_directory(MSG_PACKAGE)) / 'msg')
    except Exception:  # noqa: BLE001 - no ament index, or the package is not installed there
        pass
    candidates.append(Path(sys.prefix) / 'share' / MSG_PACKAGE / 'msg')
    for c in candidates:
        if c.is_dir() and any(c.glob('*.msg')):
            return c
    raise BagError(src, f'no message definitions of {MSG_PACKAGE} found (looked in {src} and '
                   + ', '.join(str(c) for c in candidates) + ')')


@functools.cache
def custom_types() -> dict:
    """rosbags field definitions of every ``ros2_tire_ride_msgs/msg/*`` type."""
    types: dict = {}
    for path in sorted(msg_defs_dir().glob('*.msg')):
        try:
            types.update(get_types_from_msg(path.read_text(), f'{MSG_PACKAGE}/msg/{path.stem}'))
        except Exception as exc:  # noqa: BLE001 - a broken .msg file is a user-visible problem
            raise BagError(path, f'cannot parse message definition: {exc}') from None
    return types


#: rosbags base type -> its rosidl name (what rclpy's ``get_fields_and_field_types()`` says)
_ROSIDL = {'float64': 'double', 'float32': 'float', 'bool': 'boolean', 'byte': 'octet', 'char': 'uint8'}


def field_types(typestore, msgtype: str) -> dict:
    """Field name -> rosidl type of ``msgtype`` (as rclpy's ``get_fields_and_field_types()``, without rclpy):
    the layout :class:`~ros2_tire_ride.cdr.HeaderLayout` encodes and decodes."""
    from rosbags.typesys.base import Nodetype

    def name(node):
        kind, arg = node
        if kind == Nodetype.BASE:                         # (type, string bound)
            return _ROSIDL.get(arg[0], arg[0]) + (f'<{arg[1]}>' if arg[1] else '')
        if kind == Nodetype.NAME:
            return arg.replace('/msg/', '/')
        if kind == Nodetype.ARRAY:                        # (element, length)
            return f'{name(arg[0])}[{arg[1]}]'
        return f'sequence<{name(arg[0])}' + (f', {arg[1]}>' if arg[1] else '>')   # SEQUENCE: (element, bound)
    return {field: name(node) for field, node in typestore.fielddefs[msgtype][1]}


def suite_typestore(store: str = 'ROS2_KILTED'):
    """A fresh typestore: ``Stores.<store>`` plus the suite's custom types."""
    ts = get_typestore(getattr(Stores, store))
    ts.register(custom_types())
    return ts


def _types_from_definition(msgdef, msgtype: str) -> dict:
    if msgdef.format == MessageDefinitionFormat.MSG:
        return get_types_from_msg(msgdef.data, msgtype)
    if msgdef.format == MessageDefinitionFormat.IDL:
        sep = '=' * 80 + '\n'
        if msgdef.data.startswith(sep + 'IDL: '):
            types = {}
            for part in msgdef.data.split(sep)[1:]:
                _hdr, idl = part.split('\n', 1)
                types.update(get_types_from_idl(idl))
            return types
        return get_types_from_idl(msgdef.data)
    return {}


def bag_typestore(connections, path=None):
    """Typestore for a bag: Kilted + the suite's types + the definitions the bag carries.

    The bag's own definitions win (they describe its bytes); a definition
    that cannot be parsed is ignored when the type is known otherwise.
    Returns ``(typestore, problems)``: ``problems`` maps a type to the reason
    its bag definition was not usable.
    """
    from rosbags.typesys import TypesysError

    extra: dict = {}
    problems = {}
    seen = set()
    for c in connections:
        if c.msgtype in seen or c.msgdef is None or c.msgdef.format == MessageDefinitionFormat.NONE:
            continue
        seen.add(c.msgtype)
        try:
            extra.update(_types_from_definition(c.msgdef, c.msgtype))
        except Exception as exc:  # noqa: BLE001 - a bad definition in a bag
            problems[c.msgtype] = f'message definition in the bag cannot be parsed: {exc}'
    types = dict(custom_types())
    types.update(extra)
    ts = get_typestore(Stores.ROS2_KILTED)
    try:
        ts.register(types)              # cheap: only the types Kilted lacks are added
    except TypesysError:
        # the bag defines a type differently (another distro, an older msg): its definition wins
        full = dict(get_typestore(Stores.ROS2_KILTED).fielddefs)
        full.update(types)
        ts = get_typestore(Stores.EMPTY)
        ts.register(full)
    return ts, problems
