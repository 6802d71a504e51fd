"""Physical bounds of every number a user hands the planner: one home for all of them.

Reference files, serve requests, the Python API's states and a layout's ``[initial]`` table are
refused beyond them (with the field named), so that nothing is planned in overflow: squares of
1e6 m and products of 1e3 m/s stay far from float range, and an angle of 1e6 rad still carries
its sine and cosine to about 1e-10. Times are not bounded (epoch timestamps are real client
input), only required to be finite.
"""

#: |x|, |y| of a pose or a reference [m].
MAX_COORDINATE = 1e6
#: |psi| of a pose or a reference, and |angle| of a wheel [rad].
MAX_HEADING = 1e6
#: |vx|, |vy| [m/s] and |omega| [rad/s] of a velocity; a reference's speed between samples [m/s].
MAX_SPEED = 1e3
#: Longest closed loop one run plans (about 2.8 h at tau = 0.01 s).
MAX_STEPS = 1_000_000
