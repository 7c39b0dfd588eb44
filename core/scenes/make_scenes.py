#!/usr/bin/env python3
"""Writes the sample SCENE.json files next to this script.

    python3 core/scenes/make_scenes.py

Obstacles are points every 5 cm along wall and box outlines (what a 2-D lidar map gives).
The paths are what a coarse global planner returns: a few waypoints that weave between the
boxes, not a smooth trajectory. Each path is checked to keep a margin from every obstacle
point before the file is written. The output is deterministic; commit the JSON.

The scenes set the clearance reward eta = 1 explicitly: with eta = 10 the MPC prefers standing
still to driving past the staggered boxes.
"""

import json
import math
import os
import sys

SPACING = 0.05  # m between obstacle points


def wall(a, b):
    """Points every SPACING metres from a to b, both ends included."""
    n = max(1, math.ceil(math.dist(a, b) / SPACING))
    return [(a[0] + (b[0] - a[0]) * i / n, a[1] + (b[1] - a[1]) * i / n) for i in range(n + 1)]


def box(lo, hi):
    """Outline of the axis-aligned box with corners lo and hi."""
    corners = [lo, (hi[0], lo[1]), hi, (lo[0], hi[1]), lo]
    points = []
    for a, b in zip(corners, corners[1:]):
        points += wall(a, b)[:-1]
    return points


def post(centre, radius):
    """Outline of a round post."""
    n = max(8, math.ceil(2 * math.pi * radius / SPACING))
    return [
        (centre[0] + radius * math.cos(2 * math.pi * i / n),
         centre[1] + radius * math.sin(2 * math.pi * i / n))
        for i in range(n)
    ]


def segment_distance(p, a, b):
    """Distance from point p to segment ab."""
    dx, dy = b[0] - a[0], b[1] - a[1]
    t = ((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / (dx * dx + dy * dy)
    t = min(1.0, max(0.0, t))
    return math.dist(p, (a[0] + t * dx, a[1] + t * dy))


def path_clearance(path, obstacles):
    """Smallest distance from the path polyline to any obstacle point."""
    return min(segment_distance(p, a, b) for a, b in zip(path, path[1:]) for p in obstacles)


def corridor_hunter():
    """Hunter 2.0 in a 2.5 m corridor along +x with staggered 1 m boxes."""
    obstacles = wall((-1.0, -1.25), (22.0, -1.25)) + wall((-1.0, 1.25), (22.0, 1.25))
    for x0, upper in [(4.0, True), (8.0, False), (12.0, True), (16.0, False)]:
        lo, hi = ((x0, 0.2), (x0 + 1.0, 1.25)) if upper else ((x0, -1.25), (x0 + 1.0, -0.2))
        obstacles += box(lo, hi)
    path = [(0.0, 0.0), (2.0, 0.0), (3.2, -0.5), (5.3, -0.5), (6.5, 0.0),
            (7.2, 0.5), (9.3, 0.5), (10.5, 0.0), (11.2, -0.5), (13.3, -0.5),
            (14.5, 0.0), (15.2, 0.5), (17.3, 0.5), (18.5, 0.0), (20.0, 0.0)]
    scene = {
        "robot": {"kinematics": "ackermann", "length": 0.98, "width": 0.745,
                  "wheelbase": 0.65, "rear_overhang": 0.165, "max_speed": 1.5,
                  "max_steer": 0.461, "max_accel": 1.0, "max_steer_rate": 1.0},
        "start": [0.0, 0.0, 0.0],
        "goal": [20.0, 0.0, 0.0],
        "path": path,
        "ref_speed": 1.0,
        "obstacles": obstacles,
        "params": {"q_s": 1.0, "p_v": 1.0, "eta": 1.0, "d_max": 1.0, "d_min": 0.1},
        "dt": 0.1,
        "horizon": 10,
        "max_steps": 600,
        "goal_tolerance": 0.3,
    }
    return scene, 0.5


def field_diff():
    """A 0.5 × 0.43 m diff-drive robot crossing a walled 12 × 8 m field of boxes and posts."""
    obstacles = box((-1.0, -1.0), (11.0, 7.0))
    for lo, hi in [((2.1, 0.9), (2.9, 1.7)), ((4.5, 2.9), (5.5, 3.5)), ((7.2, 3.9), (7.8, 4.5)),
                   ((0.7, 2.7), (1.3, 3.3)), ((6.1, 5.3), (6.9, 5.8)), ((8.4, 1.2), (9.2, 2.0))]:
        obstacles += box(lo, hi)
    for centre in [(4.0, 1.2), (3.5, 3.0), (6.2, 2.0), (8.6, 5.9), (9.2, 3.4), (1.6, -0.2)]:
        obstacles += post(centre, 0.15)
    path = [(0.0, 0.0), (1.0, 1.2), (1.7, 2.2), (3.0, 2.3), (4.2, 2.2), (5.4, 2.3),
            (6.4, 2.9), (7.5, 3.2), (8.4, 3.6), (8.4, 4.8), (10.0, 6.0)]
    scene = {
        "robot": {"kinematics": "diff", "length": 0.5, "width": 0.43, "max_speed": 1.0,
                  "max_omega": 1.5, "max_accel": 1.0, "max_steer_rate": 3.0},
        "start": [0.0, 0.0, 0.87],
        "goal": [10.0, 6.0, 0.64],
        "path": path,
        "ref_speed": 0.8,
        "obstacles": obstacles,
        "params": {"eta": 1.0, "d_max": 0.5},
        "dt": 0.1,
        "horizon": 10,
        "max_steps": 600,
        "goal_tolerance": 0.2,
    }
    return scene, 0.4


def coords(points, per_line=6):
    """Arrays of points, several per line, rounded to 0.1 mm."""
    items = [json.dumps([round(v, 4) for v in p]) for p in points]
    lines = [", ".join(items[i:i + per_line]) for i in range(0, len(items), per_line)]
    return "[\n    " + ",\n    ".join(lines) + "\n  ]"


def render(scene):
    """JSON text with one top-level key per line and compact point lists."""
    parts = []
    for key, value in scene.items():
        if key in ("path", "obstacles"):
            text = coords(value)
        else:
            text = json.dumps(value)
        parts.append(f'  "{key}": {text}')
    return "{\n" + ",\n".join(parts) + "\n}\n"


HUNTER = {"kinematics": "ackermann", "length": 0.98, "width": 0.745, "wheelbase": 0.65,
          "rear_overhang": 0.165, "max_speed": 1.5, "max_steer": 0.461, "max_accel": 1.0,
          "max_steer_rate": 1.0}
DIFF = {"kinematics": "diff", "length": 0.508, "width": 0.43, "max_speed": 1.5,
        "max_omega": 2.0, "max_accel": 1.5, "max_steer_rate": 4.0}


def straight(robot, obstacles, length):
    """`robot` following the straight path y = 0 from the origin to x = length."""
    return {
        "robot": robot,
        "start": [0.0, 0.0, 0.0],
        "goal": [length, 0.0, 0.0],
        "path": [(0.0, 0.0), (length, 0.0)],
        "ref_speed": 1.0,
        "obstacles": obstacles,
        "dt": 0.1,
        "horizon": 10,
        "max_steps": 400,
        "goal_tolerance": 0.3,
    }


def overlap(robot, depth):
    """A 1 x 1 m box beside the straight path, reaching `depth` metres into the footprint swept
    along it; the far side is open for 1.5 m beyond the path."""
    edge = robot["width"] / 2 - depth
    obstacles = box((5.0, edge), (6.0, edge + 1.0)) + wall((-1.0, -1.5), (13.0, -1.5))
    return straight(robot, obstacles, 12.0)


def slalom():
    """Hunter on a straight path through 0.3 m posts 0.2 m either side of it, 4 m apart."""
    obstacles = []
    for n, x in enumerate([3.0, 7.0, 11.0, 15.0]):
        obstacles += post((x, 0.2 if n % 2 == 0 else -0.2), 0.15)
    return straight(HUNTER, obstacles, 18.0)


def post_field():
    """The diff-drive robot on a straight path through a field of 0.15 m posts, some on the
    path; posts are at least 0.9 m apart, so a gap is always wider than the robot."""
    seed, centres = 7, []
    while len(centres) < 30:
        seed = (seed * 6364136223846793005 + 1442695040888963407) % 2**64
        x = 1.5 + (seed >> 40) / 2**24 * 10.0
        seed = (seed * 6364136223846793005 + 1442695040888963407) % 2**64
        y = -2.0 + (seed >> 40) / 2**24 * 4.0
        if all(math.dist((x, y), c) >= 0.9 for c in centres):
            centres.append((x, y))
    obstacles = [p for c in centres for p in post(c, 0.075)]
    return straight(DIFF, obstacles, 13.0)


def overlapping():
    """The scenes whose straight path runs into an obstacle (the MPC must leave it)."""
    scenes = {}
    for name, robot in [("hunter", HUNTER), ("diff", DIFF)]:
        for depth in (0.1, 0.2, 0.3):
            scenes[f"overlap_{name}_{round(depth * 100)}"] = overlap(robot, depth)
    scenes["slalom_hunter"] = slalom()
    scenes["post_field_diff"] = post_field()
    return scenes


def main():
    here = os.path.dirname(os.path.abspath(__file__))
    for name, make in [("corridor_hunter", corridor_hunter), ("field_diff", field_diff)]:
        scene, margin = make()
        clearance = path_clearance(scene["path"], scene["obstacles"])
        if clearance < margin:
            sys.exit(f"{name}: path passes {clearance:.3f} m from an obstacle (< {margin} m)")
        target = os.path.join(here, f"{name}.json")
        with open(target, "w", encoding="utf-8") as f:
            f.write(render(scene))
        print(f"{target}: {len(scene['obstacles'])} obstacle points, "
              f"path clearance {clearance:.2f} m")
    for name, scene in overlapping().items():
        target = os.path.join(here, f"{name}.json")
        with open(target, "w", encoding="utf-8") as f:
            f.write(render(scene))
        print(f"{target}: {len(scene['obstacles'])} obstacle points, path runs into them")


if __name__ == "__main__":
    main()
