"""The live view of a run: a Rerun stream and a Foxglove WebSocket server, fed by a
subscriber that may fall behind (``panto run --live``, ``--foxglove``; docs/live.md).

The live node's process runs BLAS on one thread (:mod:`panto_sim.ros.process`), set here
before its modules load numpy."""

from panto_sim.ros.process import single_threaded_blas

single_threaded_blas()


class LiveViewError(RuntimeError):
    """A viewer or server of the live view cannot be started (one line: what and why)."""
