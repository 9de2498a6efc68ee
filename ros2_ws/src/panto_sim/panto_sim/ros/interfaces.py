"""Incompatible types on the panto topics, reported in one line each.

DDS matches a publisher and a subscriber by topic and type *name*; an endpoint with another
type name on a panto topic never matches, and one with the same name but another definition
(a controller built against a different ``.msg``) may match and then have its samples
dropped or misread. Both are silent in DDS. ROS 2 Jazzy carries a hash of each endpoint's
type definition (RIHS01, REP 2011) in the graph, so every panto node compares the graph's
endpoints of its topics with the types of :data:`panto_sim.topics.TYPES` and the hashes of
the installed definitions, and logs one line per incompatible endpoint::

    incompatible type on /pantograph/command: publisher /pi uses panto_msgs/msg/
    ActuatorCommand (RIHS01_7c487ee926c7, another definition), panto uses
    panto_msgs/msg/ActuatorCommand (RIHS01_2d6e1c7f0a55)

An endpoint without a hash (a plain DDS client) is compared by type name only. (Fast DDS of
Jazzy does not raise rmw's incompatible-type event for either case, so the graph is asked.)
"""

from __future__ import annotations

import functools
import json
import os
from dataclasses import dataclass

from panto_sim.topics import TYPES

#: Text every report line starts with (``panto run`` collects these lines from the logs).
MARK = 'incompatible type on '
#: Graph check period of :func:`watch` [s]: every topic is asked once in it.
CHECK_PERIOD = 1.0
#: Node names the graph gives endpoints of participants that are no ROS 2 node.
_NO_NODE = ('', '_NODE_NAME_UNKNOWN_', '_CREATED_BY_BARE_DDS_APP_')
_KIND = {1: 'publisher', 2: 'subscriber'}


@dataclass(frozen=True)
class Endpoint:
    """One endpoint of the graph on a topic (what the mismatch line needs)."""

    topic: str
    kind: str               # 'publisher' or 'subscriber'
    node: str               # '/namespace/name', or '' for a participant without ROS node
    type_name: str          # 'pkg/msg/Type'
    type_hash: str          # 'RIHS01_<64 hex>', or '' if the endpoint announces none
    gid: bytes = b''


def short(type_hash: str) -> str:
    """'RIHS01_' and the first 12 hex digits: enough to tell two definitions apart."""
    return type_hash[:19] if type_hash else 'no type hash'


@functools.lru_cache(maxsize=None)
def installed_hash(type_name: str) -> str:
    """RIHS01 hash of the installed definition of ``pkg/msg/Type`` ('' if not found)."""
    try:
        from ament_index_python.packages import get_package_share_directory

        package, kind, name = type_name.split('/')
        path = os.path.join(get_package_share_directory(package), kind, f'{name}.json')
        with open(path, encoding='utf-8') as stream:
            hashes = json.load(stream)['type_hashes']
    except (ValueError, KeyError, OSError, LookupError):
        return ''
    return next((h['hash_string'] for h in hashes if h['type_name'] == type_name), '')


def mismatch(endpoint: Endpoint, expected_type: str, expected_hash: str) -> str | None:
    """The report line of ``endpoint`` if its type is not ``expected_type`` (name or hash)."""
    same_name = endpoint.type_name == expected_type
    if same_name and (not endpoint.type_hash or not expected_hash
                      or endpoint.type_hash == expected_hash):
        return None
    who = endpoint.node or 'a foreign DDS participant (no ROS node)'
    theirs = endpoint.type_name if not same_name else \
        f'{endpoint.type_name} ({short(endpoint.type_hash)}, another definition)'
    ours = expected_type + (f' ({short(expected_hash)})' if expected_hash else '')
    return f'{MARK}{endpoint.topic}: {endpoint.kind} {who} uses {theirs}, panto uses {ours}'


def graph_endpoints(node, topics) -> list:
    """The :class:`Endpoint` s of the graph on ``topics`` (publishers and subscribers)."""
    out = []
    for topic in topics:
        try:
            infos = node.get_publishers_info_by_topic(topic) + \
                node.get_subscriptions_info_by_topic(topic)
        except Exception:  # noqa: BLE001 - the context is shutting down: nothing to check
            return out
        for info in infos:
            name = info.node_name
            who = '' if name in _NO_NODE else \
                f'{info.node_namespace.rstrip("/")}/{name}'
            type_hash = str(info.topic_type_hash)
            out.append(Endpoint(topic, _KIND.get(int(info.endpoint_type), 'endpoint'), who,
                                info.topic_type, '' if type_hash == 'INVALID' else type_hash,
                                bytes(info.endpoint_gid)))
    return out


class InterfaceWatch:
    """The incompatible endpoints a node has seen on ``topics`` (each reported once)."""

    def __init__(self, node, topics=None, log=True):
        self.node = node
        self.topics = {t: TYPES[t] for t in (topics or TYPES)}
        self.log = log
        self.lines = []               # every report line so far, in order
        self._seen = set()
        self._order = list(self.topics)
        self._next = 0

    def check(self, topics=None) -> list:
        """Ask the graph about ``topics`` (default: all of them); returns the new report
        lines (and logs each as a warning)."""
        new = []
        for endpoint in graph_endpoints(self.node, self.topics if topics is None else topics):
            expected = self.topics[endpoint.topic]
            line = mismatch(endpoint, expected, installed_hash(expected))
            key = (endpoint.gid, line)
            if line is None or key in self._seen:
                continue
            self._seen.add(key)
            if line not in self.lines:
                self.lines.append(line)
                new.append(line)
                if self.log:
                    self.node.get_logger().warning(line)
        return new

    def check_next(self) -> list:
        """:meth:`check` of the next topic in turn (one per call)."""
        topic = self._order[self._next]
        self._next = (self._next + 1) % len(self._order)
        return self.check((topic,))


def watch(node, topics=None, period: float = CHECK_PERIOD) -> InterfaceWatch:
    """Check ``node``'s graph for incompatible types now and every topic again once per
    ``period`` s: a timer asks about one topic at a time (the whole graph takes 1-2 ms with
    a run's endpoints, longer than the slack of a 1 kHz paced step; one topic is a tenth)."""
    interface_watch = InterfaceWatch(node, topics)
    interface_watch.check()
    node.create_timer(period / len(interface_watch.topics), interface_watch.check_next)
    return interface_watch
