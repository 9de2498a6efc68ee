"""Settings of the live-view node (its ROS parameters), declared once as data (ROS-free).

``panto run`` / ``panto replay`` set them from ``--live``, ``--foxglove`` and their
companions (:mod:`panto_sim.cli.live_options`); ``ros2 run panto_sim live --ros-args -p ...``
takes them directly.
"""

from __future__ import annotations

from panto_sim import topics as panto_topics
from panto_sim.hil.settings import NodeParameters, Setting
from panto_sim.live.decimate import DISPLAY_RATE
from panto_sim.live.foxglove_view import DEFAULT_PORT as FOXGLOVE_PORT
from panto_sim.live.rerun_view import DEFAULT_PORT as RERUN_PORT
from panto_sim.live.rerun_view import DEFAULT_WEB_PORT, VIEWERS

LOOPBACK = '127.0.0.1'
OFF = -1
#: The topics of the live view: every panto topic but the clock ({topic: 'pkg/msg/Type'}).
LIVE_TOPICS = {t: name for t, name in panto_topics.TYPES.items()
               if t != panto_topics.CLOCK_TOPIC}

LIVE_SETTINGS = (
    Setting('rerun_port', OFF, f'gRPC port of the Rerun stream (panto run --live uses '
            f'{RERUN_PORT}; 0 = a free port; -1 = no Rerun view)', '-', int_range=(-1, 65535)),
    Setting('web_port', DEFAULT_WEB_PORT, 'HTTP port of the bundled Rerun web viewer (0 = a '
            'free port)', '-', int_range=(0, 65535)),
    Setting('viewer', VIEWERS[0], 'web: serve the bundled web viewer and print its URL; '
            'native: start the native Rerun viewer', choices=VIEWERS),
    Setting('foxglove_port', OFF, f'port of the Foxglove WebSocket server (panto run '
            f'--foxglove uses {FOXGLOVE_PORT}; 0 = a free port; -1 = none)', '-',
            int_range=(-1, 65535)),
    Setting('host', LOOPBACK, 'address the Rerun and Foxglove servers bind to (loopback: '
            'watch from another machine through an SSH tunnel, docs/live.md)'),
    Setting('display_rate', DISPLAY_RATE, 'samples shown per series and second of simulation '
            'time', 'Hz', float_range=(0.1, 1e6)),
    Setting('window', 0.0, 'time axis of the Rerun series: the last window seconds before the '
            'newest data; 0 = the whole run, 0 to its duration', 's', float_range=(0.0, 1e6)),
    Setting('wait_for_client', 0.0, 'wait up to this long for a Foxglove client to subscribe '
            'before subscribing to the run (a plant that waits for this node starts then)', 's',
            float_range=(0.0, 3600.0)),
    Setting('queue_depth', 100, 'keep-last queue of each best-effort subscription: how many '
            'messages the view may fall behind before it drops the oldest', 'messages',
            int_range=(1, 100000)),
    Setting('recording_id', '', 'name of the run in the viewer (default: '
            'live_<date>_<time>)'),
)
#: The live-view node's parameters.
PARAMETERS = NodeParameters('live', LIVE_SETTINGS, summary='the live view of a run: Rerun '
                            'stream and Foxglove server fed by a best-effort subscriber '
                            '(live.md)')
SETTINGS_BY_NAME = {s.name: s for s in LIVE_SETTINGS}
