"""Obstacle avoidance (``vfh.variant``): a steering direction from a range scan and a target
direction. :mod:`.vfh` is the lab report's VFH (``report``), :mod:`.vfh_plus` VFH+
(``vfh_plus``); :mod:`.avoidance` is the stage's table of variants and its dispatch."""
