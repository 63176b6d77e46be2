"""The ``physics`` backend: peg-in-hole contact simulated in MuJoCo (docs/physics.md).

Import :mod:`pegimp_ros.robot.physics.backend` (or choose ``physics`` in the registry) to load
MuJoCo; this package itself imports nothing heavy.
"""
