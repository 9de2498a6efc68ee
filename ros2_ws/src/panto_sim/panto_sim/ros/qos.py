"""QoS of panto's topics (shared by every node, the recorder and the replay tool).

| topic                | reliability | history         | durability      | why                    |
|----------------------|-------------|-----------------|-----------------|------------------------|
| /pantograph/state    | reliable    | keep last 5000  | volatile        | no sample lost at 1 kHz|
| /contact_force       | reliable    | keep last 5000  | volatile        | controllers see every F|
| /pantograph/command  | reliable    | keep last 5000  | volatile        | every u reaches plant  |
| /catenary/support    | reliable    | keep last 5000  | volatile        | every step has a sample|
| /clock               | reliable    | keep last 100   | volatile        | drives sim-time peers  |
|  (peers' tick input) | reliable    | keep last 1     | volatile        | only the newest tick   |
| /diagnostics         | reliable    | keep last 10    | volatile        | 1 Hz status            |
| /pantograph/run_info | reliable    | keep last 1     | transient local | late joiners get it    |

A depth of 5000 holds five seconds of data at 1 kHz: a subscriber that stalls for up to five
seconds loses nothing, and a sample lost by the transport is still in the writer's history
when the next heartbeat (Fast DDS default period 3 s) asks for its repair. Reliable
publishers also serve best-effort subscribers. KEEP_ALL is not used: a dead but still
matched subscriber would then block the simulator's publish calls.
"""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

STATE_TOPIC = '/pantograph/state'
CONTACT_FORCE_TOPIC = '/contact_force'
COMMAND_TOPIC = '/pantograph/command'
SUPPORT_TOPIC = '/catenary/support'
CLOCK_TOPIC = '/clock'
DIAGNOSTICS_TOPIC = '/diagnostics'
RUN_INFO_TOPIC = '/pantograph/run_info'

STREAM_DEPTH = 5000

STREAM_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=STREAM_DEPTH,
                        reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)
CLOCK_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)
#: The catenary and the feedforward act on the newest tick only: they publish every step up
#: to tick + lookahead, so skipping older ticks loses nothing and saves a callback a step.
CLOCK_TICK_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                            reliability=ReliabilityPolicy.RELIABLE,
                            durability=DurabilityPolicy.VOLATILE)
DIAGNOSTICS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                             reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.VOLATILE)
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)

TOPIC_QOS = {
    STATE_TOPIC: STREAM_QOS,
    CONTACT_FORCE_TOPIC: STREAM_QOS,
    COMMAND_TOPIC: STREAM_QOS,
    SUPPORT_TOPIC: STREAM_QOS,
    CLOCK_TOPIC: CLOCK_QOS,
    DIAGNOSTICS_TOPIC: DIAGNOSTICS_QOS,
    RUN_INFO_TOPIC: LATCHED_QOS,
}
