"""Path following (``pure_pursuit.variant``): progress along the reference path, the target
direction and curvature, the cruise speed. :mod:`.pure_pursuit` is the report's (``report``),
:mod:`.matlab_pure_pursuit` MATLAB's (``matlab``), :mod:`.regulated_pure_pursuit` Nav2's
(``regulated``); :mod:`.follower` is the stage's dispatch by each lane's variant."""
