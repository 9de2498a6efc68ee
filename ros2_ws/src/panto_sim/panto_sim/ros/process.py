"""What a panto node process sets before numpy is loaded (no imports but ``os``).

numpy's and scipy's OpenBLAS start a pool of worker threads each; after a call large enough
to use them (the catenary's assembly and factorization are), the workers spin for ~0.1 s
before they sleep. In a realtime run every thread of a node is SCHED_FIFO
(:mod:`panto_sim.hil.realtime`), so a spinning worker holds a core at the node's priority:
measured, the catenary's held the second core for the 100 ms up to and into the first steps,
and the line fell 5-8 ms behind the simulator. The node processes compute with small or
banded matrices, so BLAS runs on the calling thread: :func:`single_threaded_blas` sets
``OPENBLAS_NUM_THREADS`` (unless the environment does) before the node modules import numpy.
"""

import os

#: The environment of a node process (a value set in the environment takes precedence).
NODE_ENVIRONMENT = {'OPENBLAS_NUM_THREADS': '1'}


def single_threaded_blas() -> None:
    """Set :data:`NODE_ENVIRONMENT` where the environment does not (numpy not loaded yet)."""
    for name, value in NODE_ENVIRONMENT.items():
        os.environ.setdefault(name, value)
