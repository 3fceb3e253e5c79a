"""quadii: ground-station offboard flight controller for micro quadrotors.

Frames inside quadii (REP 103): world ENU (x east, y north, z up), body FLU
(x forward, y left, z up). Quaternions are (w, x, y, z), body -> world.
MAVLink's NED/FRD appear only in :mod:`link.frames`.
"""

__version__ = "0.1.0"
