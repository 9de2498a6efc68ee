"""The ``panto`` command line, assembled from the commands the packages register.

Each package lists its commands in the entry-point group ``panto.commands`` of its
``setup.py`` (as ros2cli assembles its verbs); see :mod:`panto_sim.cli.main`.
"""
