"""Worlds beyond hand-written geometry: layout generators now; occupancy grids (ROS maps, BARN,
MovingAI) are planned to live here too, each converting into the batched arrays of
:mod:`purevfh.sim.world`."""
