"""QoS profiles as rosbag2 stores them in a recording (``offered_qos_profiles``), ROS-free.

A profile is a plain dict with the keys rosbag2 (metadata version 9) writes: policies as
lower-case strings, durations as ``{'sec': ..., 'nsec': ...}`` with rmw's "infinite" as
``(9223372036, 854775807)``. The channel metadata holds a YAML sequence of them.
"""

from __future__ import annotations

import yaml

from panto_sim import topics

#: rmw's "infinite" duration (RMW_DURATION_INFINITE) as rosbag2 writes it [s, ns].
INFINITE_DURATION = (9223372036, 854775807)
_INFINITE_NS = INFINITE_DURATION[0] * 1_000_000_000 + INFINITE_DURATION[1]
#: Key order of a profile, as rosbag2 writes it.
KEYS = ('history', 'depth', 'reliability', 'durability', 'deadline', 'lifespan', 'liveliness',
        'liveliness_lease_duration', 'avoid_ros_namespace_conventions')


def qos_dict(history='keep_last', depth=10, reliability='reliable', durability='volatile',
             deadline_ns=None, lifespan_ns=None, liveliness='automatic',
             liveliness_lease_duration_ns=None, avoid_ros_namespace_conventions=False) -> dict:
    """A QoS profile as rosbag2 stores it; durations [ns], None or 0 = infinite."""
    def duration(ns):
        ns = _INFINITE_NS if not ns or ns >= _INFINITE_NS else int(ns)
        return {'sec': ns // 1_000_000_000, 'nsec': ns % 1_000_000_000}

    return {'history': str(history).lower(), 'depth': int(depth),
            'reliability': str(reliability).lower(), 'durability': str(durability).lower(),
            'deadline': duration(deadline_ns), 'lifespan': duration(lifespan_ns),
            'liveliness': str(liveliness).lower(),
            'liveliness_lease_duration': duration(liveliness_lease_duration_ns),
            'avoid_ros_namespace_conventions': bool(avoid_ros_namespace_conventions)}


def offered_profile(topic: str) -> dict:
    """The profile panto's publishers offer on ``topic`` (:data:`panto_sim.topics.OFFERED`;
    unknown topics: the stream profile)."""
    qos = topics.OFFERED.get(topic, topics.STREAM_QOS)
    return qos_dict(history=qos.history, depth=qos.depth, reliability=qos.reliability,
                    durability=qos.durability)


def qos_profiles_yaml(profiles) -> str:
    """``offered_qos_profiles`` text: the YAML sequence rosbag2 writes (block style)."""
    ordered = [{key: profile[key] for key in KEYS} for profile in profiles]
    return yaml.safe_dump(ordered, sort_keys=False, default_flow_style=False).rstrip('\n')


def parse_qos_profiles(text: str) -> list:
    """The profiles of an ``offered_qos_profiles`` text (list of dicts; [] if unreadable)."""
    if not text:
        return []
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError:
        return []
    return [p for p in value if isinstance(p, dict)] if isinstance(value, list) else []
