"""The simulation model: pure functions over batched NumPy arrays.

Conventions used everywhere in ``purevfh.sim`` (and mirrored by the compiled kernels):

* **Lanes.** A batch simulates ``N`` independent robots ("lanes"), one per run configuration.
  Every per-lane quantity is an array whose first axis is the lane: scalars per lane have shape
  ``(N,)``, range scans ``(N, B)``, polar histograms ``(N, S)``, obstacles ``(N, M, k)``.
  No step of the simulation loops over lanes in Python.
* **Units.** SI throughout: metres [m], seconds [s], radians [rad], m/s, rad/s. Parameter names
  carry their unit as a suffix (``lookahead_m``, ``max_speed_mps``, ``fov_deg`` is the only
  degree-valued input and is converted at the boundary).
* **Frames.** World frame: x right, y up, angles counter-clockwise from +x. Robot frame: x forward,
  y to the left; a robot-frame angle is measured from the heading, positive to the left.
  Angles are wrapped to ``[-pi, pi)``.
* **Padding.** Obstacle arrays of different lanes are padded to a common count ``M`` with rows of
  NaN; every geometry function treats an all-NaN row as "no obstacle" (never hit, infinitely far).
* **Dtype.** Both the reference NumPy path and the compiled fast path in ``purevfh.kernels``
  compute in float64; the kernels are tested against this reference.
* **Layout.** One folder per stage, mirrored file by file in ``purevfh.kernels``:
  ``sense/lidar.py``, ``follow/`` (``follower.py`` and the path followers), ``avoid/``
  (``avoidance.py``, ``vfh.py``, ``vfh_plus.py``), ``navigate/`` (``navigator.py``,
  ``recovery.py``), ``motion/robot.py``, driven by ``simulate.py``. A stage with an algorithm
  choice has one table of its variants in its module (``VARIANTS``, a
  :class:`~purevfh.sim.variants.StageTable`), which runs each lane's variant on its own lanes
  (docs/architecture.md).
"""
