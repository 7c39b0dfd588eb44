#!/usr/bin/env python3
"""Writes the scene graph fixtures of serp-gcot (deterministic; run from anywhere).

- home.json: one floor, 7 rooms (kitchen, living room, corridor, bathroom, two bedrooms,
  study), 34 objects, doors 0.8-1.2 m wide;
- office.json: two floors joined by stairs, 9 rooms;
- corridor.json: the start of serp-sim's corridor scenario, for the daemon's end-to-end test;
- hovsg-mini/graph/{floors,rooms,objects}/*.json: a tiny HOV-SG export (y up), one
  floor, three rooms whose footprints touch (no explicit doors).

Coordinates of the serp files are metres, z up. Rooms are axis-aligned boxes given by
(x0, y0, x1, y1); a room's position is its centre at half the storey height.
"""

import json
import re
from pathlib import Path

HERE = Path(__file__).resolve().parent
STOREY = 2.6  # m, floor to ceiling


def room(rid, tag, box, z0=0.0, height=STOREY, objects=(), description=""):
    x0, y0, x1, y1 = box
    r = {
        "id": rid,
        "tag": tag,
        "position": [(x0 + x1) / 2, (y0 + y1) / 2, z0 + height / 2],
        "size": [x1 - x0, y1 - y0, height],
    }
    if description:
        r["description"] = description
    r["objects"] = [obj(*o, z0=z0) for o in objects]
    return r


def obj(oid, tag, xyz, size, affordances=(), description="", z0=0.0):
    o = {
        "id": oid,
        "tag": tag,
        "position": [xyz[0], xyz[1], z0 + xyz[2]],
        "size": list(size),
    }
    if affordances:
        o["affordances"] = list(affordances)
    if description:
        o["description"] = description
    return o


def door(a, b, xyz, width, state=None):
    d = {"from": a, "to": b, "position": list(xyz), "width": width}
    if state:
        d["state"] = state
    return d


def floor(fid, boxes, rooms, z0=0.0):
    x0 = min(b[0] for b in boxes)
    y0 = min(b[1] for b in boxes)
    x1 = max(b[2] for b in boxes)
    y1 = max(b[3] for b in boxes)
    return {
        "id": fid,
        "tag": "floor",
        "position": [(x0 + x1) / 2, (y0 + y1) / 2, z0 + STOREY / 2],
        "size": [x1 - x0, y1 - y0, STOREY],
        "rooms": rooms,
    }


def home():
    boxes = {
        "kitchen": (0, 0, 4, 4),
        "living_room": (0, 4, 4, 10),
        "corridor": (4, 0, 6, 10),
        "bathroom": (6, 0, 9, 3),
        "bedroom_1": (6, 3, 10, 6.5),
        "bedroom_2": (6, 6.5, 10, 10),
        "study": (10, 6.5, 13, 10),
    }
    objects = {
        "kitchen": [
            ("kitchen_sink", "sink", (0.4, 1.0, 0.9), (0.6, 0.8, 0.2), ["wash", "fill"],
             "steel sink under the window"),
            ("fridge", "fridge", (0.4, 3.4, 0.9), (0.7, 0.7, 1.8), ["store", "cool"],
             "tall fridge-freezer"),
            ("stove", "stove", (0.4, 2.2, 0.9), (0.6, 0.6, 0.1), ["cook", "heat"]),
            ("microwave", "microwave", (1.5, 0.3, 1.0), (0.5, 0.4, 0.3), ["heat"]),
            ("kettle", "kettle", (1.0, 0.3, 0.95), (0.2, 0.2, 0.25), ["boil"]),
            ("kitchen_table", "table", (2.6, 2.0, 0.75), (1.2, 0.8, 0.05), ["place", "eat"]),
            ("kitchen_chair_1", "chair", (2.6, 1.4, 0.45), (0.45, 0.45, 0.9), ["sit"]),
            ("kitchen_chair_2", "chair", (2.6, 2.6, 0.45), (0.45, 0.45, 0.9), ["sit"]),
        ],
        "living_room": [
            ("sofa", "sofa", (1.0, 8.0, 0.4), (0.9, 2.2, 0.8), ["sit", "lie"],
             "grey three-seat sofa"),
            ("tv", "television", (3.7, 8.0, 1.1), (0.1, 1.2, 0.7), ["watch"]),
            ("coffee_table", "table", (2.2, 8.0, 0.4), (0.6, 1.2, 0.05), ["place"]),
            ("bookshelf_living", "bookshelf", (0.2, 5.0, 1.0), (0.35, 1.0, 2.0), ["store"]),
            ("armchair", "armchair", (1.2, 5.8, 0.4), (0.8, 0.8, 0.9), ["sit"]),
            ("plant", "potted plant", (3.6, 9.6, 0.5), (0.4, 0.4, 1.0), ["water"]),
            ("remote", "remote control", (2.2, 7.8, 0.45), (0.05, 0.18, 0.03), ["pick"]),
        ],
        "corridor": [
            ("shoe_rack", "shoe rack", (4.3, 0.6, 0.4), (0.35, 0.9, 0.8), ["store"]),
            ("coat_hanger", "coat hanger", (5.7, 0.6, 1.6), (0.1, 0.6, 0.3), ["hang"]),
        ],
        "bathroom": [
            ("toilet", "toilet", (8.6, 0.5, 0.4), (0.4, 0.7, 0.8), ["flush"]),
            ("bathroom_sink", "sink", (7.0, 0.3, 0.85), (0.5, 0.4, 0.2), ["wash"]),
            ("bathtub", "bathtub", (7.9, 2.3, 0.3), (1.7, 0.75, 0.6), ["bathe"]),
            ("towel", "towel", (6.2, 2.5, 1.2), (0.05, 0.5, 0.8), ["dry", "pick"]),
        ],
        "bedroom_1": [
            ("bed_1", "bed", (8.5, 4.8, 0.3), (2.0, 1.6, 0.6), ["sleep", "lie"],
             "double bed"),
            ("wardrobe_1", "wardrobe", (9.7, 3.6, 1.0), (0.6, 1.2, 2.0), ["store"]),
            ("nightstand_1", "nightstand", (9.7, 5.9, 0.3), (0.4, 0.4, 0.6), ["place"]),
            ("lamp_1", "lamp", (9.7, 5.9, 0.8), (0.2, 0.2, 0.4), ["switch"]),
            ("alarm_clock", "alarm clock", (9.6, 5.8, 0.65), (0.1, 0.05, 0.1), ["pick"]),
        ],
        "bedroom_2": [
            ("bed_2", "bed", (8.5, 8.9, 0.3), (2.0, 1.0, 0.6), ["sleep", "lie"],
             "single bed"),
            ("wardrobe_2", "wardrobe", (9.7, 6.9, 1.0), (0.6, 1.0, 2.0), ["store"]),
            ("toy_box", "toy box", (6.8, 9.4, 0.25), (0.6, 0.4, 0.5), ["store"]),
            ("basketball", "basketball", (6.8, 9.4, 0.62), (0.24, 0.24, 0.24),
             ["pick", "play"], "orange basketball on the toy box"),
        ],
        "study": [
            ("study_desk", "desk", (12.3, 8.2, 0.75), (0.7, 1.4, 0.05), ["place", "work"]),
            ("office_chair", "chair", (11.7, 8.2, 0.5), (0.6, 0.6, 1.0), ["sit"]),
            ("computer", "computer", (12.4, 8.2, 0.95), (0.2, 0.5, 0.4), ["work"]),
            ("bookshelf_study", "bookshelf", (10.3, 9.7, 1.0), (0.35, 1.0, 2.0), ["store"]),
        ],
    }
    tags = {"living_room": "living room", "bedroom_1": "bedroom", "bedroom_2": "bedroom"}
    rooms = [
        room(rid, tags.get(rid, rid), box, objects=objects[rid])
        for rid, box in boxes.items()
    ]
    edges = [
        door("kitchen", "corridor", (4.0, 2.0, 1.0), 0.9),
        door("kitchen", "living_room", (2.0, 4.0, 1.0), 1.0),
        door("living_room", "corridor", (4.0, 7.0, 1.0), 1.2),
        door("corridor", "bathroom", (6.0, 1.5, 1.0), 0.8),
        door("corridor", "bedroom_1", (6.0, 4.75, 1.0), 0.9),
        door("corridor", "bedroom_2", (6.0, 8.25, 1.0), 0.9),
        door("bedroom_2", "study", (10.0, 8.25, 1.0), 0.8),
    ]
    return {
        "scene": "home",
        "root": {"id": "house", "tag": "building",
                 "floors": [floor("ground_floor", list(boxes.values()), rooms)]},
        "edges": edges,
    }


def office():
    level_2 = 3.5  # m, height of the upper floor
    ground = {
        "lobby": (0, 0, 6, 5),
        "corridor_1": (6, 0, 8, 12),
        "kitchenette": (0, 5, 6, 8),
        "restroom_1": (0, 8, 6, 12),
        "meeting_room": (8, 0, 14, 6),
    }
    upper = {
        "corridor_2": (6, 0, 8, 12),
        "open_office": (0, 0, 6, 12),
        "manager_office": (8, 0, 14, 5),
        "server_room": (8, 5, 14, 12),
    }
    objects = {
        "lobby": [
            ("reception_desk", "desk", (3.0, 2.0, 0.55), (2.0, 0.8, 1.1), ["place"],
             "curved reception desk"),
            ("waiting_sofa", "sofa", (1.0, 4.2, 0.4), (2.0, 0.9, 0.8), ["sit"]),
            ("lobby_plant", "potted plant", (5.5, 0.5, 0.6), (0.5, 0.5, 1.2), ["water"]),
        ],
        "corridor_1": [
            ("fire_extinguisher", "fire extinguisher", (7.9, 6.0, 0.4), (0.2, 0.2, 0.6),
             ["pick"]),
        ],
        "kitchenette": [
            ("office_sink", "sink", (0.4, 6.5, 0.9), (0.6, 0.8, 0.2), ["wash", "fill"]),
            ("office_fridge", "fridge", (0.4, 7.5, 0.9), (0.7, 0.7, 1.8), ["store", "cool"]),
            ("coffee_machine", "coffee machine", (2.0, 5.3, 1.05), (0.4, 0.4, 0.5),
             ["brew"]),
            ("water_dispenser", "water dispenser", (5.6, 7.6, 0.6), (0.35, 0.35, 1.2),
             ["fill"]),
        ],
        "restroom_1": [
            ("office_toilet", "toilet", (0.5, 11.5, 0.4), (0.4, 0.7, 0.8), ["flush"]),
            ("restroom_sink", "sink", (3.0, 8.3, 0.85), (0.5, 0.4, 0.2), ["wash"]),
        ],
        "meeting_room": [
            ("meeting_table", "table", (11.0, 3.0, 0.75), (3.0, 1.4, 0.05), ["place"]),
            ("projector", "projector", (11.0, 3.0, 2.4), (0.3, 0.3, 0.15), ["project"]),
            ("whiteboard", "whiteboard", (13.9, 3.0, 1.5), (0.05, 2.0, 1.2), ["write"]),
        ],
        "corridor_2": [
            ("corridor_bin", "waste bin", (6.2, 1.0, 0.3), (0.3, 0.3, 0.6), ["dispose"]),
        ],
        "open_office": [
            ("desk_1", "desk", (1.5, 2.0, 0.75), (1.6, 0.8, 0.05), ["place", "work"]),
            ("desk_2", "desk", (1.5, 5.0, 0.75), (1.6, 0.8, 0.05), ["place", "work"]),
            ("desk_3", "desk", (4.5, 2.0, 0.75), (1.6, 0.8, 0.05), ["place", "work"]),
            ("printer", "printer", (5.5, 11.5, 0.5), (0.6, 0.5, 1.0), ["print"],
             "shared laser printer"),
            ("laptop", "laptop", (1.5, 2.0, 0.8), (0.35, 0.25, 0.03), ["pick", "work"]),
        ],
        "manager_office": [
            ("manager_desk", "desk", (11.0, 2.5, 0.75), (1.8, 0.9, 0.05), ["place", "work"]),
            ("manager_chair", "chair", (11.0, 1.7, 0.5), (0.6, 0.6, 1.1), ["sit"]),
            ("filing_cabinet", "cabinet", (13.7, 0.5, 0.65), (0.5, 0.6, 1.3), ["store"]),
        ],
        "server_room": [
            ("server_rack", "server rack", (11.0, 11.5, 1.0), (0.6, 1.0, 2.0), []),
        ],
    }
    tags = {"corridor_1": "corridor", "corridor_2": "corridor", "restroom_1": "restroom",
            "manager_office": "office", "open_office": "office",
            "meeting_room": "meeting room", "server_room": "server room"}
    floors = [
        floor("level_0", list(ground.values()),
              [room(r, tags.get(r, r), b, objects=objects[r]) for r, b in ground.items()]),
        floor("level_1", list(upper.values()),
              [room(r, tags.get(r, r), b, z0=level_2, objects=objects[r])
               for r, b in upper.items()], z0=level_2),
    ]
    edges = [
        door("lobby", "corridor_1", (6.0, 4.5, 1.0), 1.2),
        door("kitchenette", "corridor_1", (6.0, 6.5, 1.0), 0.9),
        door("restroom_1", "corridor_1", (6.0, 10.0, 1.0), 0.8),
        door("meeting_room", "corridor_1", (8.0, 3.0, 1.0), 1.0),
        door("lobby", "kitchenette", (3.0, 5.0, 1.0), 0.9),
        # stairs at the far end of the corridors, half-way up
        door("corridor_1", "corridor_2", (7.0, 11.0, level_2 / 2), 1.1),
        door("open_office", "corridor_2", (6.0, 6.0, level_2 + 1.0), 1.2),
        door("manager_office", "corridor_2", (8.0, 2.5, level_2 + 1.0), 0.9),
        door("server_room", "corridor_2", (8.0, 8.5, level_2 + 1.0), 0.8, "blocked"),
    ]
    return {
        "scene": "office",
        "root": {"id": "office_building", "tag": "building", "floors": floors},
        "edges": edges,
    }


def corridor():
    """The first metres of serp-sim's corridor scenario as a scene graph (same frame: the
    robot starts at (1, 0)): an entry and a hall joined by the full-width opening at
    x = 3 m, a notice board short of the scenario's first box (x = 6 m)."""
    boxes = {"entry": (0, -1.2, 3, 1.2), "hall": (3, -1.2, 5.5, 1.2)}
    objects = {
        "entry": [("coat_hook", "coat hook", (0.3, 1.1, 1.6), (0.1, 0.2, 0.1), ["hang"])],
        "hall": [("notice_board", "notice board", (4.6, 0.3, 1.5), (0.05, 0.8, 0.6), ["read"],
                  "cork board with the fire plan")],
    }
    rooms = [room(rid, rid, box, objects=objects[rid]) for rid, box in boxes.items()]
    return {
        "scene": "corridor",
        "root": {"id": "sim_corridor", "tag": "building",
                 "floors": [floor("corridor_floor", list(boxes.values()), rooms)]},
        "edges": [door("entry", "hall", (3.0, 0.0, 1.0), 2.4)],
    }


def hovsg_mini(out):
    """A HOV-SG export: y is up, footprints are ground-plane [x, z] points."""
    zero, height = 0.1, 2.6
    footprints = {  # (x0, z0, x1, z1) in HOV-SG's ground plane
        "0_0": (0.0, 0.0, 4.0, 3.0),
        "0_1": (4.1, 0.0, 8.0, 3.0),  # a 0.1 m wall from 0_0
        "0_2": (0.0, 3.0, 4.0, 6.0),  # shares 0_0's far side; only a corner with 0_1
    }
    names = {"0_0": "kitchen", "0_1": "bedroom", "0_2": "living room"}
    views = {"0_0": [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]],
             "0_1": [[0.0, 0.0, 1.0, 0.0]],
             "0_2": []}

    def box8(x0, y0, z0, x1, y1, z1):
        return [[x, y, z] for x in (x0, x1) for y in (y0, y1) for z in (z0, z1)]

    objects = {
        # merged objects carry their 8 box corners [x, y, z] ...
        "0_0_0": ("0_0", "sink", box8(0.5, 0.8, 0.2, 1.1, 1.0, 0.7), [0.5, 0.5, 0.0, 0.0]),
        # ... unmerged ones their ground-plane points [x, z]
        "0_0_1": ("0_0", "refrigerator",
                  [[3.0, 0.2], [3.6, 0.2], [3.6, 0.9], [3.0, 0.9]], [0.0, 0.5, 0.5, 0.0]),
        "0_1_0": ("0_1", "bed", box8(5.0, 0.1, 0.5, 7.0, 0.6, 2.1), ""),
        "0_2_0": ("0_2", "sofa", box8(0.5, 0.1, 4.0, 2.5, 0.9, 5.0), [0.0, 0.0, 0.0, 1.0]),
        "0_2_1": ("0_2", "tv", box8(3.8, 0.9, 4.0, 3.9, 1.6, 5.2), [0.0, 0.0, 1.0, 1.0]),
    }
    graph = out / "graph"
    for sub in ("floors", "rooms", "objects"):
        (graph / sub).mkdir(parents=True, exist_ok=True)
    write(graph / "floors" / "0.json", {
        "floor_id": "0",
        "name": "floor_0",
        "rooms": list(footprints),
        "vertices": box8(0.0, zero, 0.0, 8.0, zero + height, 6.0),
        "floor_height": height,
        "floor_zero_level": zero,
    })
    for rid, (x0, z0, x1, z1) in footprints.items():
        points = [[x, z] for x in (x0, (x0 + x1) / 2, x1) for z in (z0, (z0 + z1) / 2, z1)]
        write(graph / "rooms" / f"{rid}.json", {
            "room_id": rid,
            "name": names[rid],
            "floor_id": "0",
            "objects": [o for o, v in objects.items() if v[0] == rid],
            "vertices": points,
            "room_height": height,
            "room_zero_level": zero,
            "embeddings": views[rid],
            "represent_images": [0, 10],
        })
    for oid, (rid, name, vertices, embedding) in objects.items():
        write(graph / "objects" / f"{oid}.json", {
            "object_id": oid,
            "vertices": vertices,
            "room_id": rid,
            "name": name,
            "embedding": embedding,
        })

def hovsg_house(out):
    """A two-floor HOV-SG export the way HOV-SG writes one for a real house: rooms named by
    its room classifier, objects carrying only the open-vocabulary label it gave them (some
    in snake_case), their merged 8-corner boxes, footprints that touch where walls are
    shared, no doors and no stairs. y is up; footprints are ground-plane [x, z] points."""
    height, levels = 2.6, {"0": 0.0, "1": 3.0}
    rooms = {  # id: (floor, name, (x0, z0, x1, z1))
        "0_0": ("0", "kitchen", (0.0, 0.0, 4.0, 4.0)),
        "0_1": ("0", "living room", (4.1, 0.0, 10.0, 4.0)),
        "0_2": ("0", "hallway", (0.0, 4.1, 10.0, 5.6)),
        "0_3": ("0", "bathroom", (0.0, 5.7, 3.0, 8.0)),
        "0_4": ("0", "office", (3.1, 5.7, 7.0, 8.0)),
        "1_0": ("1", "corridor", (0.0, 4.1, 10.0, 5.6)),
        "1_1": ("1", "bedroom", (0.0, 0.0, 5.0, 4.0)),
        "1_2": ("1", "bedroom", (5.1, 0.0, 10.0, 4.0)),
        "1_3": ("1", "bathroom", (0.0, 5.7, 3.0, 8.0)),
        "1_4": ("1", "kids room", (3.1, 5.7, 8.0, 8.0)),
    }
    objects = {  # room: [(label, (x, z) centre, (w, d, h) size m, height of bottom m)]
        "0_0": [("refrigerator", (0.5, 0.5), (0.7, 0.7, 1.8), 0.0),
                ("kitchen_cabinet", (2.0, 0.3), (1.8, 0.6, 0.9), 0.0),
                ("sink", (2.0, 0.3), (0.6, 0.5, 0.2), 0.9),
                ("stove", (3.4, 0.4), (0.6, 0.6, 0.9), 0.0),
                ("dining table", (2.0, 2.6), (1.4, 0.9, 0.75), 0.0),
                ("chair", (1.2, 2.6), (0.45, 0.45, 0.9), 0.0),
                ("chair", (2.8, 2.6), (0.45, 0.45, 0.9), 0.0),
                ("mug", (2.2, 2.5), (0.08, 0.08, 0.1), 0.75)],
        "0_1": [("couch", (7.0, 3.4), (2.2, 0.9, 0.8), 0.0),
                ("armchair", (5.0, 2.0), (0.8, 0.8, 0.9), 0.0),
                ("coffee_table", (7.0, 2.2), (1.1, 0.6, 0.45), 0.0),
                ("tv_monitor", (7.0, 0.2), (1.2, 0.1, 0.7), 0.5),
                ("potted_plant", (9.5, 0.5), (0.4, 0.4, 1.0), 0.0),
                ("bookshelf", (4.5, 0.3), (1.0, 0.35, 2.0), 0.0)],
        "0_2": [("shoe_rack", (1.0, 4.4), (0.9, 0.35, 0.8), 0.0),
                ("mirror", (5.0, 4.2), (0.6, 0.05, 1.2), 0.6)],
        "0_3": [("toilet", (0.5, 7.5), (0.4, 0.7, 0.8), 0.0),
                ("sink", (1.5, 7.7), (0.5, 0.4, 0.85), 0.0),
                ("bathtub", (2.2, 6.5), (1.6, 0.75, 0.6), 0.0),
                ("towel", (1.0, 5.8), (0.5, 0.05, 0.7), 0.8)],
        "0_4": [("desk", (5.0, 7.5), (1.4, 0.7, 0.75), 0.0),
                ("office_chair", (5.0, 6.9), (0.6, 0.6, 1.0), 0.0),
                ("laptop", (5.0, 7.5), (0.35, 0.25, 0.02), 0.75),
                ("printer", (6.3, 7.6), (0.45, 0.4, 0.25), 0.0)],
        "1_0": [("laundry_basket", (9.0, 4.4), (0.5, 0.4, 0.6), 0.0)],
        "1_1": [("bed", (2.5, 1.2), (2.0, 1.6, 0.55), 0.0),
                ("nightstand", (1.0, 0.3), (0.45, 0.4, 0.55), 0.0),
                ("lamp", (1.0, 0.3), (0.2, 0.2, 0.4), 0.55),
                ("wardrobe", (4.3, 3.6), (1.2, 0.6, 2.0), 0.0)],
        "1_2": [("bed", (7.5, 1.2), (1.6, 2.0, 0.55), 0.0),
                ("dresser", (9.4, 3.5), (1.0, 0.5, 0.9), 0.0),
                ("book", (9.4, 3.5), (0.15, 0.22, 0.03), 0.9)],
        "1_3": [("shower", (0.5, 7.5), (0.9, 0.9, 2.1), 0.0),
                ("toilet", (2.5, 7.5), (0.4, 0.7, 0.8), 0.0),
                ("sink", (1.5, 5.9), (0.5, 0.4, 0.85), 0.0)],
        "1_4": [("basketball", (4.0, 6.5), (0.24, 0.24, 0.24), 0.0),
                ("teddy_bear", (6.0, 7.5), (0.3, 0.2, 0.35), 0.5),
                ("toy_box", (6.0, 7.5), (0.8, 0.5, 0.5), 0.0),
                ("bed", (7.0, 6.5), (1.0, 1.9, 0.45), 0.0)],
    }

    def box8(x0, y0, z0, x1, y1, z1):
        return [[r3(x), r3(y), r3(z)] for x in (x0, x1) for y in (y0, y1) for z in (z0, z1)]

    graph = out / "graph"
    for sub in ("floors", "rooms", "objects"):
        (graph / sub).mkdir(parents=True, exist_ok=True)
    for fid, zero in levels.items():
        write(graph / "floors" / f"{fid}.json", {
            "floor_id": fid,
            "name": f"floor_{fid}",
            "rooms": [r for r, v in rooms.items() if v[0] == fid],
            "vertices": box8(0.0, zero, 0.0, 10.0, zero + height, 8.0),
            "floor_height": height,
            "floor_zero_level": zero,
        })
    for rid, (fid, name, (x0, z0, x1, z1)) in rooms.items():
        ids = [f"{rid}_{k}" for k in range(len(objects[rid]))]
        write(graph / "rooms" / f"{rid}.json", {
            "room_id": rid,
            "name": name,
            "floor_id": fid,
            "objects": ids,
            "vertices": [[x, z] for x in (x0, x1) for z in (z0, z1)],
            "room_height": height,
            "room_zero_level": levels[fid],
            "embeddings": [],
        })
        for oid, (label, (x, z), (w, d, h), bottom) in zip(ids, objects[rid]):
            y0 = levels[fid] + bottom
            write(graph / "objects" / f"{oid}.json", {
                "object_id": oid,
                "vertices": box8(x - w / 2, y0, z - d / 2, x + w / 2, y0 + h, z + d / 2),
                "room_id": rid,
                "name": label,
                "embedding": "",
            })


def r3(x):
    return round(x, 3)


def write(path, doc, indent=None):
    text = json.dumps(doc, indent=indent)
    # keep short lists of numbers and strings on one line
    text = re.sub(r"\[\s+([^\[\]{}]*?)\s+\]", lambda m: "[" + " ".join(m.group(1).split()) + "]", text)
    path.write_text(text + "\n")


if __name__ == "__main__":
    write(HERE / "home.json", home(), indent=1)
    write(HERE / "office.json", office(), indent=1)
    write(HERE / "corridor.json", corridor(), indent=1)
    hovsg_mini(HERE / "hovsg-mini")
    hovsg_house(HERE / "hovsg-house")
