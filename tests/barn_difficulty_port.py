"""Test oracle: a straight port of the BARN paper's difficulty measures, loop for loop.

Re-expressed (no code copied) from dperille/jackal-map-creation at commit
295ca5cc7b9b0ecea93013f0c49c5a1ca4352151 (the code behind Perille et al. 2020, Python 2):
``gen_world_ca.py`` (``JackalMap._jmap_from_obs_map`` / ``_open``: the configuration space),
``c_space.py`` (``jackal_radius = 2``) and ``difficulty_quant.py`` (``DifficultyMetrics`` with
``disp_radius = 3``, ``avg_all_metrics``). Everything is in cells, on ``list`` grids indexed
``[row][col]``, following the original's control flow step by step, quirks included (they are
noted where they occur); :mod:`purevfh.worlds.barn_difficulty` computes the same numbers with
NumPy, and tests/test_barn_difficulty.py holds the two equal.
"""

from __future__ import annotations

import heapq
import math

#: Cells the robot covers on each side of its centre cell (a 5 x 5 footprint), c_space.py.
ROBOT_RADIUS_CELLS = 2
#: The dispersion radius difficulty_quant.main and gen_world_ca.main pass (disp_radius = 3).
DISPERSION_RADIUS_CELLS = 3


def _in_map(grid, r, c):
    return 0 <= r < len(grid) and 0 <= c < len(grid[0])


def c_space(grid, radius=ROBOT_RADIUS_CELLS):
    """A cell is blocked when any obstacle lies in the (2 radius + 1)^2 square around it
    (cells of the square outside the array count as free)."""
    rows, cols = len(grid), len(grid[0])
    out = [[0] * cols for _ in range(rows)]
    for r in range(rows):
        for c in range(cols):
            for rr in range(r - radius, r + radius + 1):
                for cc in range(c - radius, c + radius + 1):
                    if _in_map(grid, rr, cc) and grid[rr][cc] == 1:
                        out[r][c] = 1
    return out


def closest_wall(cmap, r, c):
    """Best-first search from (r, c) over 8-neighbours, each cell keyed by its Euclidean
    distance from (r, c) at discovery; the key of the first obstacle taken off the queue."""
    tie = 0  # the original's PriorityQueue compares keys only; any tie order gives this value
    queue = [(0.0, tie, r, c)]
    seen = {(r, c)}
    while queue:
        d, _, pr, pc = heapq.heappop(queue)
        if cmap[pr][pc] == 1:
            return d
        for nr in range(pr - 1, pr + 2):
            for nc in range(pc - 1, pc + 2):
                if _in_map(cmap, nr, nc) and (nr, nc) not in seen:
                    tie += 1
                    heapq.heappush(queue, (math.sqrt((nr - r) ** 2 + (nc - c) ** 2), tie, nr, nc))
                    seen.add((nr, nc))
    return (len(cmap) - 1) // 2  # no obstacle at all: Python 2's integer (rows - 1) / 2


def visibility(cmap, r, c):
    """Mean over the 8 king-move directions of the free run from (r, c) itself (counted) up to
    the first obstacle or the array's edge, each cell worth its step length (1 or sqrt 2);
    every direction counts, also those leaving through the open ends (commit 947fe6f)."""
    total, axes = 0.0, 0
    for dr in (-1, 0, 1):
        for dc in (-1, 0, 1):
            if dr == 0 and dc == 0:
                continue
            run, rr, cc = 0.0, r, c
            while _in_map(cmap, rr, cc) and cmap[rr][cc] != 1:
                run += math.sqrt(dr * dr + dc * dc)
                rr, cc = rr + dr, cc + dc
            total += run
            axes += 1
    return total / axes


#: The 16 dispersion directions (row step, col step) in the original's list order. Quirk: the
#: third quadrant is listed 180, 243, 225, 207 degrees (counting the changes in this order).
DISPERSION_MOVES = ((0, 1), (1, 2), (1, 1), (2, 1), (1, 0), (2, -1), (1, -1), (1, -2), (0, -1),
                    (-2, -1), (-1, -1), (-1, -2), (-1, 0), (-2, 1), (-1, 1), (-1, 2))


def dispersion(cmap, r, c, radius=DISPERSION_RADIUS_CELLS):
    """Cyclic count of changes between 'an obstacle within the radius' and not along the 16
    directions; -1 on an obstacle cell."""
    if cmap[r][c] == 1:
        return -1
    walls = []
    for dr, dc in DISPERSION_MOVES:
        count, wall, rr, cc = 0, False, r, c
        while count < radius and not wall:
            rr, cc = rr + dr, cc + dc
            if not _in_map(cmap, rr, cc):
                break
            if cmap[rr][cc] == 1:
                wall = True
            # quirk: only a component equal to +2 makes a step count 2 (so (1, 2) takes 2
            # steps within radius 3, (1, -2) takes 3)
            count += 2 if (dr == 2 or dc == 2) else 1
        walls.append(wall)
    changes = sum(1 for i in range(len(walls) - 1) if walls[i] != walls[i + 1])
    return changes + (1 if walls[0] != walls[-1] else 0)


def axis_distance(cmap, r, c, axis):
    """Free length along ``axis`` both ways from (r, c), (r, c) itself not counted, each free
    cell stepped onto worth its step length; -1 on an obstacle cell."""
    if cmap[r][c] == 1:
        return -1
    dist = 0.0
    for dr, dc in (axis, (-axis[0], -axis[1])):
        rr, cc = r, c
        while cmap[rr][cc] != 1:
            rr, cc = rr + dr, cc + dc
            if not _in_map(cmap, rr, cc):
                break
            if cmap[rr][cc] != 1:
                dist += math.sqrt(dr * dr + dc * dc)
    return dist


#: The characteristic dimension's axes: horizontal, two diagonals, vertical.
AXES = ((0, 1), (1, 1), (1, 0), (1, -1))


def characteristic_dimension(cmap, r, c):
    """Minimum of :func:`axis_distance` over the 4 axes (start value rows + cols)."""
    best = len(cmap) + len(cmap[0])
    for axis in AXES:
        best = min(best, axis_distance(cmap, r, c, axis))
    return best


def tortuosity(path):
    """Arc length through the path's points over the distance between its ends [-]."""
    arc = 0.0
    for i in range(1, len(path)):
        arc += math.sqrt((path[i][0] - path[i - 1][0]) ** 2 + (path[i][1] - path[i - 1][1]) ** 2)
    return arc / math.sqrt((path[0][0] - path[-1][0]) ** 2 + (path[0][1] - path[-1][1]) ** 2)


def avg_all_metrics(grid, path):
    """The five measures of ``avg_all_metrics`` on the C-space of ``grid``: the first four
    averaged over every point of ``path`` as given (the published paths repeat their start
    point, which is counted twice), in cells, and tortuosity."""
    cmap = c_space([[int(v) for v in row] for row in grid])
    pts = [(int(p[0]), int(p[1])) for p in path]
    n = len(pts)
    return [sum(closest_wall(cmap, r, c) for r, c in pts) / n,
            sum(visibility(cmap, r, c) for r, c in pts) / n,
            sum(dispersion(cmap, r, c) for r, c in pts) / n,
            sum(characteristic_dimension(cmap, r, c) for r, c in pts) / n,
            tortuosity(pts)]
