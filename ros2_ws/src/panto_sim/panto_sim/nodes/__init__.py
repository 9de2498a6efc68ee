"""The node processes (one Node subclass per module); importing the package limits BLAS to one
thread before numpy loads (:mod:`panto_sim.ros.process`)."""

from panto_sim.ros.process import single_threaded_blas

single_threaded_blas()
