#!/usr/bin/env python3
"""Writes the GCOT task suite: house scene graphs and tasks with accepted answers.

    python3 gcot/suite/make_suite.py [--out DIR]

writes DIR/houses/<house>.json (serp's hierarchical scene graph JSON, the format of
gcot/graphs/home.json) and DIR/tasks/<house>.json (15 searching and 15 planning tasks per
house), DIR defaulting to this script's directory, and prints a Markdown table of the
houses. Deterministic: every house has its own seeded random.Random, so re-running
reproduces the files byte for byte.

Houses are laid out floor by floor along a spine (a hallway, a landing, or the open
living space of a loft) with a row of rooms on either side; every room opens onto the
spine unless it is reached only through a neighbour (an en-suite, a garage), extra doors
between neighbouring rooms make loops, and stairs join the spines (or other rooms) of
consecutive floors. Objects come from one catalogue per room kind, so tags and
affordances are consistent across houses; small objects stand on furniture (a cup on a
table: its bottom at the table's top).

Accepted groups are derived by rule: all objects with the asked tag (or a tag it is the
head noun of: "table" covers "coffee table"), all objects
affording the asked need, all rooms of the asked kind, each restricted to the named room
kind or floor when the instruction names one.
"""

import argparse
import heapq
import json
import math
import random
import re
import sys
from collections import deque
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.dont_write_bytecode = True  # leave no __pycache__ in gcot/graphs when tests run this
sys.path.insert(0, str(HERE.parent / "graphs"))
from make_graphs import STOREY, door, floor, room, write  # noqa: E402

LEVEL = 3.0  # m, floor-to-floor height (storey plus slab)
SEARCHING = 15  # searching tasks per house
PLANNING = 15  # planning tasks per house

ROOM_TAGS = {
    "kitchen": "kitchen", "living": "living room", "dining": "dining room",
    "bedroom": "bedroom", "bathroom": "bathroom", "study": "study", "hallway": "hallway",
    "landing": "landing", "entrance": "entrance hall", "laundry": "laundry room",
    "garage": "garage", "playroom": "playroom", "gym": "gym", "cinema": "home cinema",
    "library": "library", "balcony": "balcony",
}

# Per room kind: (tag, size [w, d, h] m, affordances, count or (min, max), parent tag or
# None for floor-standing, description). Counts are drawn per room from the house's rng.
CATALOGUE = {
    "kitchen": [
        ("counter", (1.8, 0.6, 0.9), ["place"], 1, None, "worktop along the wall"),
        ("sink", (0.6, 0.5, 0.2), ["wash", "fill"], 1, "counter", "steel sink"),
        ("fridge", (0.7, 0.7, 1.8), ["store", "cool"], 1, None, "fridge-freezer"),
        ("stove", (0.6, 0.6, 0.9), ["cook", "heat", "boil"], 1, None, ""),
        ("microwave", (0.5, 0.4, 0.3), ["heat"], 1, "counter", ""),
        ("kettle", (0.2, 0.2, 0.25), ["boil"], 1, "counter", ""),
        ("toaster", (0.3, 0.2, 0.2), ["toast"], (0, 1), "counter", ""),
        ("coffee machine", (0.3, 0.4, 0.4), ["brew"], (0, 1), "counter", ""),
        ("dishwasher", (0.6, 0.6, 0.85), ["clean"], (0, 1), None, ""),
        ("cabinet", (0.8, 0.4, 0.8), ["store"], (1, 3), None, ""),
        ("table", (1.2, 0.8, 0.75), ["place", "eat"], (0, 1), None, "small kitchen table"),
        ("chair", (0.45, 0.45, 0.9), ["sit"], (0, 3), None, ""),
        ("cup", (0.08, 0.08, 0.1), ["drink", "pick"], (1, 3), "counter", ""),
        ("plate", (0.25, 0.25, 0.02), ["pick"], (1, 3), "counter", ""),
        ("bowl", (0.16, 0.16, 0.07), ["pick"], (0, 2), "counter", ""),
        ("trash can", (0.35, 0.35, 0.6), ["dispose"], 1, None, ""),
        ("potted plant", (0.25, 0.25, 0.4), ["water"], (0, 1), "counter", "basil"),
    ],
    "living": [
        ("sofa", (2.0, 0.9, 0.8), ["sit", "lie"], (1, 2), None, "three-seat sofa"),
        ("armchair", (0.8, 0.8, 0.9), ["sit"], (1, 2), None, ""),
        ("coffee table", (1.1, 0.6, 0.45), ["place", "eat"], 1, None, ""),
        ("tv stand", (1.6, 0.45, 0.5), ["store"], 1, None, ""),
        ("television", (1.2, 0.1, 0.7), ["watch"], 1, "tv stand", "flat-screen TV"),
        ("remote control", (0.05, 0.18, 0.03), ["pick"], 1, "coffee table", ""),
        ("bookshelf", (1.0, 0.35, 2.0), ["store"], (0, 2), None, ""),
        ("book", (0.15, 0.22, 0.03), ["read", "pick"], (1, 4), "bookshelf", ""),
        ("lamp", (0.4, 0.4, 1.6), ["switch"], (1, 2), None, "floor lamp"),
        ("potted plant", (0.4, 0.4, 1.0), ["water"], (1, 2), None, ""),
        ("cup", (0.08, 0.08, 0.1), ["drink", "pick"], (0, 2), "coffee table", ""),
        ("cushion", (0.45, 0.45, 0.15), ["pick"], (1, 3), "sofa", ""),
        ("side table", (0.5, 0.5, 0.55), ["place"], (0, 2), None, ""),
        ("piano", (1.5, 0.6, 1.2), ["play"], (0, 1), None, "upright piano"),
        ("rug", (2.0, 1.4, 0.02), ["place"], (0, 1), None, ""),
    ],
    "dining": [
        ("dining table", (1.8, 0.9, 0.75), ["place", "eat"], 1, None, ""),
        ("chair", (0.45, 0.45, 0.9), ["sit"], (4, 6), None, ""),
        ("sideboard", (1.6, 0.45, 0.85), ["store", "place"], 1, None, ""),
        ("glass", (0.07, 0.07, 0.12), ["drink", "pick"], (1, 3), "dining table", ""),
        ("plate", (0.25, 0.25, 0.02), ["pick"], (2, 4), "dining table", ""),
        ("vase", (0.15, 0.15, 0.3), ["pick"], (0, 1), "dining table", "vase of tulips"),
        ("lamp", (0.3, 0.3, 0.5), ["switch"], (0, 1), "sideboard", ""),
    ],
    "bedroom": [
        ("bed", (2.0, 1.6, 0.55), ["sleep", "lie"], 1, None, ""),
        ("nightstand", (0.45, 0.4, 0.55), ["place", "store"], (1, 2), None, ""),
        ("lamp", (0.2, 0.2, 0.4), ["switch"], (1, 2), "nightstand", "bedside lamp"),
        ("alarm clock", (0.12, 0.06, 0.1), ["pick"], (0, 1), "nightstand", ""),
        ("wardrobe", (1.2, 0.6, 2.0), ["store", "hang"], 1, None, ""),
        ("dresser", (1.0, 0.5, 0.9), ["store", "place"], (0, 1), None, ""),
        ("pillow", (0.6, 0.4, 0.15), ["pick"], (1, 2), "bed", ""),
        ("desk", (1.2, 0.6, 0.75), ["work", "place"], (0, 1), None, ""),
        ("chair", (0.45, 0.45, 0.9), ["sit"], (0, 1), None, ""),
        ("book", (0.15, 0.22, 0.03), ["read", "pick"], (0, 2), "nightstand", ""),
        ("laundry basket", (0.5, 0.4, 0.6), ["store"], (0, 1), None, ""),
        ("cup", (0.08, 0.08, 0.1), ["drink", "pick"], (0, 1), "nightstand", ""),
    ],
    "bathroom": [
        ("toilet", (0.4, 0.7, 0.8), ["flush"], 1, None, ""),
        ("sink", (0.5, 0.4, 0.85), ["wash", "fill"], (1, 2), None, "washbasin"),
        ("bathtub", (1.7, 0.75, 0.6), ["bathe"], (0, 1), None, ""),
        ("shower", (0.9, 0.9, 2.1), ["bathe"], 1, None, "walk-in shower"),
        ("towel rail", (0.6, 0.1, 0.8), ["hang"], 1, None, "heated towel rail"),
        ("towel", (0.5, 0.05, 0.7), ["dry", "pick"], (1, 3), "towel rail", ""),
        ("mirror", (0.6, 0.05, 0.8), ["look"], 1, None, ""),
        ("bathroom cabinet", (0.6, 0.3, 0.7), ["store"], (0, 1), None, ""),
        ("toothbrush", (0.02, 0.02, 0.19), ["pick"], (1, 2), "sink", ""),
        ("soap dispenser", (0.08, 0.05, 0.18), ["pick"], 1, "sink", ""),
        ("trash can", (0.25, 0.25, 0.35), ["dispose"], (0, 1), None, ""),
    ],
    "study": [
        ("desk", (1.4, 0.7, 0.75), ["work", "place"], 1, None, ""),
        ("office chair", (0.6, 0.6, 1.0), ["sit"], 1, None, ""),
        ("computer", (0.5, 0.2, 0.4), ["work"], 1, "desk", "desktop computer"),
        ("lamp", (0.2, 0.2, 0.45), ["switch"], 1, "desk", "desk lamp"),
        ("bookshelf", (1.0, 0.35, 2.0), ["store"], (1, 2), None, ""),
        ("book", (0.15, 0.22, 0.03), ["read", "pick"], (2, 5), "bookshelf", ""),
        ("printer", (0.45, 0.4, 0.25), ["print"], (0, 1), "desk", ""),
        ("filing cabinet", (0.5, 0.6, 1.3), ["store"], (0, 1), None, ""),
        ("armchair", (0.8, 0.8, 0.9), ["sit"], (0, 1), None, "reading chair"),
        ("potted plant", (0.35, 0.35, 0.8), ["water"], (0, 1), None, ""),
        ("cup", (0.08, 0.08, 0.1), ["drink", "pick"], (0, 1), "desk", ""),
    ],
    "hallway": [
        ("side table", (0.9, 0.35, 0.8), ["place"], (0, 1), None, "console table"),
        ("potted plant", (0.4, 0.4, 1.0), ["water"], (0, 1), None, ""),
        ("lamp", (0.3, 0.3, 1.6), ["switch"], (0, 1), None, ""),
        ("painting", (0.8, 0.05, 0.6), ["look"], (1, 2), None, ""),
    ],
    "landing": [
        ("bookshelf", (1.0, 0.35, 2.0), ["store"], (0, 1), None, ""),
        ("laundry basket", (0.5, 0.4, 0.6), ["store"], (0, 1), None, ""),
        ("painting", (0.8, 0.05, 0.6), ["look"], (1, 2), None, ""),
    ],
    "entrance": [
        ("coat rack", (0.5, 0.5, 1.8), ["hang"], 1, None, ""),
        ("shoe rack", (0.9, 0.35, 0.8), ["store"], 1, None, ""),
        ("bench", (1.0, 0.4, 0.45), ["sit"], (0, 1), None, ""),
        ("umbrella stand", (0.25, 0.25, 0.6), ["store"], (0, 1), None, ""),
        ("mirror", (0.6, 0.05, 1.2), ["look"], 1, None, ""),
        ("key bowl", (0.2, 0.2, 0.06), ["pick"], (0, 1), "shoe rack", ""),
    ],
    "laundry": [
        ("washing machine", (0.6, 0.6, 0.85), ["launder"], 1, None, ""),
        ("tumble dryer", (0.6, 0.6, 0.85), ["tumble"], (0, 1), None, ""),
        ("sink", (0.6, 0.5, 0.9), ["wash", "fill"], (0, 1), None, "utility sink"),
        ("ironing board", (1.2, 0.35, 0.9), ["iron"], 1, None, ""),
        ("laundry basket", (0.5, 0.4, 0.6), ["store"], (1, 2), None, ""),
        ("shelf", (1.0, 0.4, 1.8), ["store"], 1, None, ""),
        ("detergent bottle", (0.2, 0.1, 0.3), ["pick"], 1, "shelf", ""),
    ],
    "garage": [
        ("car", (4.3, 1.8, 1.5), ["drive"], (0, 1), None, "family car"),
        ("bicycle", (1.7, 0.6, 1.0), ["ride"], (1, 3), None, ""),
        ("workbench", (1.8, 0.7, 0.9), ["repair", "place"], 1, None, ""),
        ("toolbox", (0.5, 0.25, 0.25), ["store", "pick"], 1, "workbench", ""),
        ("shelf", (1.2, 0.5, 2.0), ["store"], (1, 2), None, "storage shelf"),
        ("freezer", (0.8, 0.7, 0.9), ["store", "cool"], (0, 1), None, "chest freezer"),
        ("lawn mower", (0.6, 1.2, 1.0), ["mow"], (0, 1), None, ""),
        ("trash can", (0.6, 0.7, 1.1), ["dispose"], 1, None, "wheelie bin"),
    ],
    "playroom": [
        ("toy box", (0.8, 0.5, 0.5), ["store"], 1, None, ""),
        ("basketball", (0.24, 0.24, 0.24), ["play", "sport", "pick"], (0, 1), "toy box", ""),
        ("teddy bear", (0.3, 0.2, 0.35), ["play", "pick"], (1, 2), "toy box", ""),
        ("game console", (0.3, 0.25, 0.06), ["play"], (0, 1), "tv stand", ""),
        ("tv stand", (1.2, 0.4, 0.5), ["store"], 1, None, ""),
        ("television", (1.0, 0.1, 0.6), ["watch"], (0, 1), "tv stand", ""),
        ("table", (1.0, 0.6, 0.55), ["place", "eat"], 1, None, "children's table"),
        ("chair", (0.35, 0.35, 0.6), ["sit"], (2, 3), None, "small chair"),
        ("bookshelf", (0.8, 0.3, 1.2), ["store"], (0, 1), None, ""),
        ("book", (0.2, 0.25, 0.02), ["read", "pick"], (1, 3), "bookshelf", "picture book"),
    ],
    "gym": [
        ("treadmill", (0.8, 1.9, 1.4), ["exercise"], 1, None, ""),
        ("exercise bike", (0.6, 1.2, 1.2), ["exercise"], (0, 1), None, ""),
        ("weight bench", (0.5, 1.3, 0.5), ["exercise", "sit"], 1, None, ""),
        ("dumbbell", (0.35, 0.12, 0.12), ["pick"], (2, 4), None, ""),
        ("yoga mat", (0.6, 1.8, 0.01), ["exercise"], (0, 1), None, ""),
        ("water dispenser", (0.35, 0.35, 1.2), ["fill", "drink"], (0, 1), None, ""),
        ("towel", (0.5, 0.05, 0.7), ["dry", "pick"], (0, 1), "weight bench", "gym towel"),
        ("mirror", (1.5, 0.05, 1.8), ["look"], 1, None, ""),
    ],
    "cinema": [
        ("projector screen", (3.0, 0.05, 1.7), ["watch"], 1, None, ""),
        ("projector", (0.4, 0.3, 0.15), ["switch"], 1, None, "ceiling projector"),
        ("sofa", (2.4, 1.0, 0.8), ["sit", "lie"], (1, 2), None, "recliner sofa"),
        ("armchair", (0.9, 0.9, 1.0), ["sit"], (0, 2), None, "recliner"),
        ("side table", (0.45, 0.45, 0.55), ["place"], (1, 2), None, ""),
        ("cup", (0.08, 0.08, 0.1), ["drink", "pick"], (0, 1), "side table", ""),
        ("speaker", (0.3, 0.3, 1.0), ["play"], (2, 4), None, "floor speaker"),
        ("remote control", (0.05, 0.18, 0.03), ["pick"], 1, "side table", ""),
    ],
    "library": [
        ("bookshelf", (1.2, 0.35, 2.2), ["store"], (3, 5), None, ""),
        ("book", (0.15, 0.22, 0.03), ["read", "pick"], (4, 8), "bookshelf", ""),
        ("armchair", (0.8, 0.8, 0.9), ["sit"], (1, 2), None, "leather armchair"),
        ("reading table", (1.0, 0.6, 0.75), ["place"], 1, None, ""),
        ("lamp", (0.4, 0.4, 1.6), ["switch"], (1, 2), None, "reading lamp"),
        ("globe", (0.4, 0.4, 0.9), ["look"], (0, 1), None, ""),
    ],
    "balcony": [
        ("potted plant", (0.4, 0.4, 0.8), ["water"], (2, 4), None, ""),
        ("table", (0.8, 0.8, 0.72), ["place", "eat"], 1, None, "garden table"),
        ("chair", (0.5, 0.5, 0.85), ["sit"], (2, 3), None, "folding chair"),
        ("watering can", (0.4, 0.2, 0.3), ["pick"], (0, 1), None, ""),
    ],
}

# What a person may ask for without naming any object: need -> (the catalogue tags a reader
# accepts as serving it, phrasings). Phrasings are written as people say them, not from the
# labels; each list is split: the first four are the tuned phrasings, the rest held out
# (no rule of the reasoner was tuned on them). The accepted group of a need is every object
# whose catalogue tag serves it.
NEEDS = {
    "wash": (["sink"], [
        "wash your hands since they are dirty", "rinse the paint off your fingers",
        "clean up your grubby hands before dinner", "scrub the mud off your hands",
        "get the soap suds off your palms", "my hands are sticky, rinse them"]),
    "sleep": (["bed"], [
        "get some sleep because you lack sleep", "take a nap", "lie down for the night",
        "I am exhausted and want to doze off",
        "time to turn in for the night", "I can barely keep my eyes open"]),
    "drink": (["cup", "glass", "water dispenser"], [
        "get something to drink from because I'm thirsty", "I am thirsty",
        "pour yourself some juice", "I need something for my lemonade",
        "my throat is parched", "fetch a vessel for the orange juice"]),
    "cool": (["fridge", "freezer"], [
        "put the ice cream somewhere cold before it melts", "keep the milk chilled",
        "store the leftovers where they stay cold", "chill the drinks for the party",
        "the butter is melting, keep it cold", "freeze these peas"]),
    "cook": (["stove"], [
        "cook the pasta because dinner is late", "fry some eggs", "simmer the soup",
        "make a stir-fry", "sear the steak", "prepare a hot meal in a pan"]),
    "heat": (["stove", "microwave"], [
        "warm up the leftovers since lunch has gone cold", "reheat the soup",
        "heat up yesterday's curry", "defrost the bread",
        "my porridge went cold, warm it up", "zap the popcorn"]),
    "boil": (["kettle", "stove"], [
        "boil water for tea because guests are coming", "make a pot of tea",
        "heat water for the instant noodles", "brew some green tea",
        "get boiling water for a hot-water bottle", "I fancy some herbal tea"]),
    "watch": (["television", "projector screen"], [
        "put on the football match since the game starts soon", "watch the evening news",
        "catch the latest episode of my series", "see a film",
        "I want to binge a show", "watch cartoons with the kids"]),
    "flush": (["toilet"], [
        "use the toilet because you need to go", "I need to pee", "go to the loo",
        "relieve yourself", "nature calls", "I need to go number two"]),
    "bathe": (["bathtub", "shower"], [
        "take a bath or a shower since you are sweaty", "rinse off the sweat after the run",
        "wash your hair", "get clean after gardening",
        "have a hot soak", "I smell, I need to get clean"]),
    "dry": (["towel"], [
        "dry your hands on a towel because they are wet", "dry off after the swim",
        "I'm dripping wet", "wipe your wet face",
        "my hair is soaking, dry it", "pat yourself dry"]),
    "water": (["potted plant"], [
        "water a plant since the soil is dry", "the leaves are wilting",
        "give the greenery a drink", "the herbs look thirsty",
        "the ferns need watering", "tend to the flowers"]),
    "read": (["book"], [
        "read a book because you are bored", "find a novel to read",
        "I want something to read", "look up a recipe in a cookbook",
        "catch up on a good story", "find some bedtime reading for the kids"]),
    "work": (["desk", "computer"], [
        "sit down to work at a desk or computer since the report is due",
        "answer my emails", "write the quarterly report", "join the video call for work",
        "I need to type up my essay", "do my homework"]),
    "sit": (["chair", "office chair", "sofa", "armchair", "bench", "weight bench"], [
        "find somewhere to sit because your legs are tired", "take a seat",
        "rest my feet for a minute", "I want to sit down",
        "my knees hurt, get off your feet", "have a seat"]),
    "eat": (["table", "dining table", "coffee table"], [
        "have a meal at a table because you are hungry", "eat your breakfast",
        "I'm starving", "where can I have lunch",
        "set out dinner somewhere", "have a snack"]),
    "launder": (["washing machine"], [
        "do the laundry since the clothes are dirty", "wash the dirty clothes",
        "clean my stained shirt", "the sheets need washing",
        "run a load of whites", "get the grass stains out of my jeans"]),
    "exercise": (["treadmill", "exercise bike", "weight bench", "yoga mat", "dumbbell"], [
        "work out because you want to keep fit", "go for a run indoors", "do some cardio",
        "train for the marathon", "burn some calories", "stretch and do some yoga"]),
    "sport": (["basketball"], [
        "I want to play some sports", "shoot some hoops", "play a ball game",
        "practice dribbling", "play a pickup game with friends", "throw a ball around"]),
    "music": (["speaker", "piano"], [
        "listen to music", "play some tunes", "listen to my favourite songs",
        "practise my scales", "I want to hear some jazz", "put on a playlist"]),
    "print": (["printer"], [
        "print the boarding pass", "I need a paper copy of this document",
        "print out the tickets", "make a hard copy of my notes",
        "get a hard copy of the contract", "run off a copy of the invoice"]),
    "hang": (["coat rack", "wardrobe"], [
        "hang up my coat", "put my jacket away", "find a place for my raincoat",
        "store my winter coat", "hang the scarf somewhere", "put away my blazer"]),
    "dispose": (["trash can"], [
        "throw away the rubbish", "get rid of this empty wrapper", "toss the banana peel",
        "dump the food scraps", "chuck out the old receipts", "dispose of the broken mug"]),
    "iron": (["ironing board"], [
        "iron my shirt", "get the creases out of my trousers", "smooth the wrinkled dress",
        "press the tablecloth", "press my suit", "flatten the crumpled collar"]),
    "teeth": (["toothbrush"], [
        "brush your teeth", "clean your teeth before bed", "scrub my molars",
        "get the spinach out of my teeth", "freshen my breath", "do my dental hygiene"]),
}

# Requests nothing in any house serves: the right answer is "not plannable". The first
# four are tuned phrasings, the rest held out.
UNSERVABLE = [
    "swim a few laps in the pool", "feed the goldfish", "saddle the horse",
    "play a round of golf", "relax in the sauna", "go skiing on the slopes",
    "milk the goats", "park the boat in the marina",
]
UNSERVABLE_TASKS = 4  # per house
TUNED_PHRASINGS = 4  # of each list above

# Houses held out whole: no rule was tuned on them, and their labels are written the way
# scene-graph builders write them (snake_case, other household names) while their tasks
# still use everyday words.
HELD_OUT_HOUSES = {"loft", "townhouse"}
# How a builder might label a catalogue tag (held-out houses); tags not listed are only
# snake_cased.
DIALECT = {
    "fridge": "refrigerator", "sofa": "couch", "television": "tv", "trash can": "garbage_bin",
    "cabinet": "cupboard", "bookshelf": "bookcase", "nightstand": "bedside_table",
    "dresser": "chest_of_drawers", "wardrobe": "closet", "sink": "washbasin", "cup": "mug",
    "potted plant": "houseplant", "side table": "end_table", "microwave": "microwave_oven",
    "stove": "cooker", "remote control": "remote", "laundry basket": "hamper",
    "coffee machine": "espresso_machine", "towel rail": "towel_bar", "painting": "picture",
    "office chair": "desk_chair", "tv stand": "tv_cabinet", "counter": "kitchen_counter",
    "bathtub": "bath_tub", "exercise bike": "stationary_bike", "speaker": "loudspeaker",
}
ROOM_DIALECT = {
    "living room": "living_room", "hallway": "corridor", "entrance hall": "foyer",
    "laundry room": "utility_room", "home cinema": "media_room", "study": "office",
    "dining room": "dining_room",
}


def label(house_name, tag, rooms=False):
    """The label `tag` gets in house `house_name`'s graph."""
    if house_name not in HELD_OUT_HOUSES:
        return tag
    table = ROOM_DIALECT if rooms else DIALECT
    return table.get(tag, tag.replace(" ", "_"))


def article(word):
    return "an" if word[0] in "aeiou" else "a"


def slug(tag):
    return tag.replace(" ", "_").replace("'", "")


# --- layout ---------------------------------------------------------------------------

def spine(level, hall, south, north, depth_s, depth_n, hall_width, links=(), closed=()):
    """One floor: `hall` = (id, kind) runs along x between a south and a north row of rooms.

    Rooms are (id, kind, width m); every room opens onto the hall except those in `closed`,
    and `links` are extra doors between neighbouring rooms. Returns (rooms, doors) with
    rooms as (id, kind, box, level) and doors as (a, b).
    """
    length = max(sum(w for *_, w in south), sum(w for *_, w in north))
    rooms = [(hall[0], hall[1], (0.0, depth_s, length, depth_s + hall_width), level)]
    for row, (y0, y1) in ((south, (0.0, depth_s)),
                          (north, (depth_s + hall_width, depth_s + hall_width + depth_n))):
        x = 0.0
        for i, (rid, kind, width) in enumerate(row):
            x1 = length if i == len(row) - 1 else x + width
            rooms.append((rid, kind, (x, y0, x1, y1), level))
            x = x1
    doors = [(hall[0], rid) for rid, *_ in rooms[1:] if rid not in closed]
    return rooms, doors + list(links)


def shared_wall(a, b):
    """The wall boxes a and b share as (axis, coordinate, lo, hi), or None; at least 1.6 m
    of it, room for a door of up to 1.4 m with its frame."""
    for axis, lo_i, hi_i, o_lo, o_hi in (("x", 0, 2, 1, 3), ("y", 1, 3, 0, 2)):
        if a[hi_i] == b[lo_i]:
            c = a[hi_i]
        elif a[lo_i] == b[hi_i]:
            c = a[lo_i]
        else:
            continue
        lo, hi = max(a[o_lo], b[o_lo]), min(a[o_hi], b[o_hi])
        if hi - lo >= 1.6:
            return axis, c, lo, hi
    return None


def passage(rng, rooms, a, b):
    """The door (or stairs, across floors) between rooms a and b, at their shared wall."""
    _, _, box_a, level_a = rooms[a]
    _, _, box_b, level_b = rooms[b]
    if level_a != level_b:
        lo_x, hi_x = max(box_a[0], box_b[0]), min(box_a[2], box_b[2])
        lo_y, hi_y = max(box_a[1], box_b[1]), min(box_a[3], box_b[3])
        if lo_x >= hi_x or lo_y >= hi_y:
            raise ValueError(f"stairs {a}-{b}: the rooms do not overlap in plan")
        z = (level_a + level_b) / 2 * LEVEL + STOREY / 2
        return door(a, b, (r2((lo_x + hi_x) / 2), r2((lo_y + hi_y) / 2), r2(z)),
                    r2(rng.uniform(1.0, 1.3)))
    wall = shared_wall(box_a, box_b)
    if wall is None:
        raise ValueError(f"door {a}-{b}: the rooms share no wall")
    axis, c, lo, hi = wall
    width = r2(rng.uniform(0.8, 1.4))
    along = r2(rng.uniform(lo + width / 2 + 0.1, hi - width / 2 - 0.1))
    xy = (c, along) if axis == "x" else (along, c)
    return door(a, b, (r2(xy[0]), r2(xy[1]), r2(level_a * LEVEL + 1.0)), width)


def r2(x):
    return round(x, 2)


# --- furnishing -----------------------------------------------------------------------

def furnish(rng, rid, kind, box):
    """The objects of room `rid` as tuples for make_graphs.room (positions absolute in x, y;
    z relative to the floor)."""
    objects, placed = [], {}
    x0, y0, x1, y1 = box
    for tag, size, affordances, count, parent, description in CATALOGUE[kind]:
        n = count if isinstance(count, int) else rng.randint(*count)
        for k in range(n):
            w, d, h = size
            if parent is None:
                x = rng.uniform(x0 + min(w, d) / 2 + 0.1, x1 - min(w, d) / 2 - 0.1)
                y = rng.uniform(y0 + min(w, d) / 2 + 0.1, y1 - min(w, d) / 2 - 0.1)
                z = h / 2
            else:
                if not placed.get(parent):
                    break
                base = placed[parent][k % len(placed[parent])]
                bx, by, bz = base["xyz"]
                bw, bd, bh = base["size"]
                x = rng.uniform(bx - bw / 2 + w / 2, bx + bw / 2 - w / 2) if bw > w else bx
                y = rng.uniform(by - bd / 2 + d / 2, by + bd / 2 - d / 2) if bd > d else by
                z = bz + bh / 2 + h / 2
            oid = f"{slug(tag)}_{rid}_{k + 1}"
            entry = {"xyz": (r2(x), r2(y), r2(z)), "size": size}
            placed.setdefault(tag, []).append(entry)
            objects.append((oid, tag, entry["xyz"], size, affordances, description))
    return objects


def build(name, seed, floors, stairs, links=()):
    """A house document and the facts tasks are derived from.

    `floors` = [(level, floor_id, rooms, doors)] from `spine`; `stairs` and `links` are
    extra (a, b) passages.
    """
    rng = random.Random(seed)
    rooms = {rid: (rid, kind, box, level)
             for _, _, rs, _ in floors for rid, kind, box, level in rs}
    descriptions = {"bed_1": "master bedroom", "guest_1": "guest bedroom"}
    doc_floors, objects = [], {}
    for level, fid, rs, _ in floors:
        nodes = []
        for rid, kind, box, _ in rs:
            objs = furnish(rng, rid, kind, box)
            objects.update({o[0]: (o[1], o[4], rid) for o in objs})
            labelled = [(o[0], label(name, o[1])) + o[2:] for o in objs]
            nodes.append(room(rid, label(name, ROOM_TAGS[kind], rooms=True), box,
                              z0=level * LEVEL, objects=labelled,
                              description=descriptions.get(rid, "")))
        doc_floors.append(floor(fid, [r[2] for r in rs], nodes, z0=level * LEVEL))
    pairs = [p for *_, doors in floors for p in doors] + list(stairs) + list(links)
    edges = [passage(rng, rooms, a, b) for a, b in pairs]
    doc = {"scene": name,
           "root": {"id": name, "tag": "building", "floors": doc_floors},
           "edges": edges}
    house = House(name, rooms, objects, pairs, [e["position"] for e in edges],
                  {f[1]: f[0] for f in floors})
    return doc, house


class House:
    """What tasks are derived from: rooms (id -> (id, kind, box, level)), objects
    (id -> (tag, affordances, room id)), passages (a, b) with their door positions, and
    floor levels."""

    def __init__(self, name, rooms, objects, passages, doors, levels):
        self.name, self.rooms, self.objects = name, rooms, objects
        self.passages, self.doors, self.levels = passages, doors, levels
        self.top = max(levels.values())

    def centre(self, rid):
        _, _, (x0, y0, x1, y1), level = self.rooms[rid]
        return ((x0 + x1) / 2, (y0 + y1) / 2, level * LEVEL + STOREY / 2)

    def route(self, start, goal):
        """(length m, rooms) of the shortest route from room `start` to room `goal`, as
        serp-gcot's SceneGraph::route measures it: start centre, the doors crossed, goal
        centre. All passages of a generated house are open and wide enough."""
        if start == goal:
            return 0.0, [start]
        # states: (passage index, room entered through it)
        heap = [(math.dist(self.centre(start), self.doors[k]), (k, b), None)
                for k, (a, b) in self.crossings(start)]
        heapq.heapify(heap)
        prev = {}
        while heap:
            cost, state, before = heapq.heappop(heap)
            if state in prev:
                continue
            prev[state] = before
            if state == "goal":
                break
            k, room_ = state
            if room_ == goal:
                heapq.heappush(heap, (cost + math.dist(self.doors[k], self.centre(goal)),
                                      "goal", state))
                continue
            for k2, (_, b) in self.crossings(room_):
                if k2 != k:
                    step = math.dist(self.doors[k], self.doors[k2])
                    heapq.heappush(heap, (cost + step, (k2, b), state))
        rooms, state = [], prev["goal"]
        while state is not None:
            rooms.append(state[1])
            state = prev[state]
        return cost, [start] + rooms[::-1]

    def crossings(self, rid):
        """(passage index, (rid, room across)) for every passage of room `rid`."""
        for k, (a, b) in enumerate(self.passages):
            if rid in (a, b):
                yield k, (rid, b if a == rid else a)

    def neighbours(self, blocked=()):
        shut = {frozenset(p) for p in blocked}
        adj = {r: [] for r in self.rooms}
        for a, b in self.passages:
            if frozenset((a, b)) not in shut:
                adj[a].append(b)
                adj[b].append(a)
        return adj

    def bfs(self, start, blocked=()):
        """Hop-shortest predecessor map from `start` over the passages not blocked."""
        adj, prev, queue = self.neighbours(blocked), {start: None}, deque([start])
        while queue:
            r = queue.popleft()
            for n in adj[r]:
                if n not in prev:
                    prev[n] = r
                    queue.append(n)
        return prev

    def room_of(self, node):
        return node if node in self.rooms else self.objects[node][2]

    def floor_phrase(self, level):
        """How people name floor `level` (0: ground) unambiguously, whatever their
        numbering habit."""
        if level == 0:
            return "on the ground floor"
        if level == self.top:
            return "on the top floor"
        if self.top == 2:
            return "on the middle floor"
        raise ValueError(f"{self.name}: no unambiguous name for floor {level}")


HOUSES = {
    "apartment": lambda: build("apartment", 11, [
        (0, "apartment_floor", *spine(
            0, ("hall_1", "hallway"),
            [("kitchen_1", "kitchen", 4), ("living_1", "living", 6.5), ("bed_1", "bedroom", 4.5)],
            [("bath_1", "bathroom", 2.6), ("bed_2", "bedroom", 3.8), ("bath_2", "bathroom", 2.6),
             ("study_1", "study", 3.5), ("balcony_1", "balcony", 3.0)],
            4.5, 3.6, 1.4, links=[("kitchen_1", "living_1"), ("living_1", "bed_1")],
            closed={"balcony_1"})),
    ], stairs=[], links=[("study_1", "balcony_1")]),
    "cottage": lambda: build("cottage", 22, [
        (0, "ground_floor", *spine(
            0, ("hall_1", "hallway"),
            [("kitchen_1", "kitchen", 4), ("dining_1", "dining", 3.8), ("living_1", "living", 5)],
            [("entrance_1", "entrance", 3), ("bath_1", "bathroom", 2.6),
             ("laundry_1", "laundry", 3), ("study_1", "study", 4.2)],
            4.2, 3.4, 1.3, links=[("kitchen_1", "dining_1"), ("dining_1", "living_1")])),
        (1, "upper_floor", *spine(
            1, ("landing_1", "landing"),
            [("bed_1", "bedroom", 4.6), ("bath_2", "bathroom", 3), ("bed_2", "bedroom", 5.2)],
            [("bed_3", "bedroom", 4.6), ("playroom_1", "playroom", 4.2), ("bath_3", "bathroom", 4)],
            4.2, 3.4, 1.3, links=[("bed_1", "bath_2")])),
    ], stairs=[("hall_1", "landing_1")]),
    "family_house": lambda: build("family_house", 33, [
        (0, "ground_floor", *spine(
            0, ("hall_1", "hallway"),
            [("garage_1", "garage", 5.8), ("laundry_1", "laundry", 3), ("kitchen_1", "kitchen", 4.6),
             ("dining_1", "dining", 4.2)],
            [("entrance_1", "entrance", 3.2), ("bath_1", "bathroom", 2.6), ("study_1", "study", 4),
             ("living_1", "living", 7.8)],
            5.0, 4.4, 1.5,
            links=[("garage_1", "laundry_1"), ("laundry_1", "kitchen_1"),
                   ("kitchen_1", "dining_1")],
            closed={"garage_1"})),
        (1, "upper_floor", *spine(
            1, ("landing_1", "landing"),
            [("bed_1", "bedroom", 5.4), ("bath_2", "bathroom", 3.2), ("bed_2", "bedroom", 4.6),
             ("bed_3", "bedroom", 4.6)],
            [("bath_3", "bathroom", 3.2), ("bed_4", "bedroom", 4.2), ("playroom_1", "playroom", 5.2),
             ("study_2", "study", 5.2)],
            4.6, 4.0, 1.4, links=[("bed_1", "bath_2"), ("bed_4", "playroom_1")],
            closed={"bath_2"})),
    ], stairs=[("hall_1", "landing_1")]),
    "townhouse": lambda: build("townhouse", 44, [
        (0, "ground_floor", *spine(
            0, ("hall_1", "hallway"),
            [("kitchen_1", "kitchen", 3.8), ("dining_1", "dining", 3.4)],
            [("entrance_1", "entrance", 2.4), ("bath_1", "bathroom", 2.2), ("garage_1", "garage", 2.6)],
            4.4, 3.6, 1.2, links=[("kitchen_1", "dining_1")])),
        (1, "first_floor", *spine(
            1, ("landing_1", "landing"),
            [("living_1", "living", 7.2)],
            [("bath_2", "bathroom", 2.0), ("study_1", "study", 3.6), ("balcony_1", "balcony", 1.6)],
            4.4, 3.6, 1.2, closed={"balcony_1"})),
        (2, "second_floor", *spine(
            2, ("landing_2", "landing"),
            [("bed_1", "bedroom", 3.8), ("bed_2", "bedroom", 3.4)],
            [("bath_3", "bathroom", 2.6), ("bed_3", "bedroom", 4.6)],
            4.4, 3.6, 1.2, links=[("bed_1", "bed_2")])),
    ], stairs=[("hall_1", "landing_1"), ("landing_1", "landing_2"),
               ("dining_1", "living_1")],
        links=[("study_1", "balcony_1")]),
    "loft": lambda: build("loft", 55, [
        (0, "loft_floor", *spine(
            0, ("living_1", "living"),
            [("kitchen_1", "kitchen", 5), ("dining_1", "dining", 4.4), ("study_1", "study", 4)],
            [("entrance_1", "entrance", 3), ("bath_1", "bathroom", 3), ("gym_1", "gym", 4.6),
             ("bed_1", "bedroom", 3.8)],
            4.6, 4.2, 5.0, links=[("kitchen_1", "dining_1"), ("dining_1", "study_1"),
                                  ("gym_1", "bed_1")])),
        (1, "mezzanine", *spine(
            1, ("landing_1", "landing"),
            [("bed_2", "bedroom", 4.4), ("bath_2", "bathroom", 3)],
            [("library_1", "library", 4.4), ("bed_3", "bedroom", 3)],
            4.6, 4.2, 1.4)),
    ], stairs=[("living_1", "landing_1")]),
    "villa": lambda: build("villa", 66, [
        (0, "ground_floor", *spine(
            0, ("hall_1", "hallway"),
            [("garage_1", "garage", 6.2), ("laundry_1", "laundry", 3.2), ("kitchen_1", "kitchen", 5.2),
             ("dining_1", "dining", 5), ("living_1", "living", 8.4)],
            [("entrance_1", "entrance", 4), ("bath_1", "bathroom", 3), ("study_1", "study", 4.6),
             ("cinema_1", "cinema", 6), ("gym_1", "gym", 5), ("guest_1", "bedroom", 5.4)],
            5.4, 4.8, 2.0,
            links=[("garage_1", "laundry_1"), ("laundry_1", "kitchen_1"),
                   ("kitchen_1", "dining_1"), ("dining_1", "living_1")])),
        (1, "upper_floor", *spine(
            1, ("landing_1", "landing"),
            [("bed_1", "bedroom", 6.4), ("bath_2", "bathroom", 3.6), ("bed_2", "bedroom", 5.2),
             ("bed_3", "bedroom", 5.2), ("library_1", "library", 7.6)],
            [("bath_3", "bathroom", 3.4), ("bed_4", "bedroom", 5), ("playroom_1", "playroom", 5.6),
             ("bath_4", "bathroom", 3.4), ("study_2", "study", 5), ("balcony_1", "balcony", 6.6),
             ("bed_5", "bedroom", 5), ("gym_2", "gym", 4.6), ("study_3", "study", 4.6)],
            5.4, 4.8, 2.0,
            links=[("bed_1", "bath_2"), ("study_2", "balcony_1"), ("bed_3", "library_1")],
            closed={"bath_2", "balcony_1"})),
    ], stairs=[("hall_1", "landing_1"), ("living_1", "library_1")]),
}


# --- tasks ----------------------------------------------------------------------------

class Goal:
    """One goal of an instruction: its phrasings (tuned, and held out) and accepted node
    ids (sorted). Goals that name their target use the same phrasings in both splits."""

    def __init__(self, key, say, group, held=None):
        self.key, self.say, self.group = key, say, sorted(group)
        self.held = held if held is not None else say

    def phrasings(self, held):
        return self.held if held else self.say


def goals(house):
    """Every goal the house supports, in a deterministic order."""
    tags, by_need = sorted({t for t, _, _ in house.objects.values()}), {}
    # a tag names every object whose tag it is the head noun of: "table" covers the
    # coffee table and the dining table, "chair" the office chair
    by_tag = {t: [o for o, (tag, _, _) in house.objects.items()
                  if tag == t or tag.endswith(" " + t)] for t in tags}
    for oid, (tag, _, _) in house.objects.items():
        for need, (serves, _) in NEEDS.items():
            if tag in serves:
                by_need.setdefault(need, []).append(oid)
    room_kinds = {}
    for rid, (_, kind, _, _) in house.rooms.items():
        room_kinds.setdefault(ROOM_TAGS[kind], []).append(rid)
    out = []
    for tag, ids in sorted(by_tag.items()):
        rooms = {house.objects[o][2] for o in ids}
        portable = all("pick" in house.objects[o][1] for o in ids)
        verbs = ["find", "go to"] + (["bring me"] if portable else [])
        det = "the" if len(ids) == 1 else article(tag)
        out.append(Goal(("tag", tag), [f"{v} {det} {tag}" for v in verbs], ids))
        # the tag restricted to one kind of room, where that excludes some of its objects
        for rtag in sorted({ROOM_TAGS[house.rooms[r][1]] for r in rooms}):
            sub = [o for o in ids if ROOM_TAGS[house.rooms[house.objects[o][2]][1]] == rtag]
            if len(sub) < len(ids):
                det = "the" if len(sub) == 1 else article(tag)
                where = "on the" if rtag == "landing" else "in the"
                out.append(Goal(("tag-in", tag, rtag),
                                [f"{v} {det} {tag} {where} {rtag}" for v in verbs], sub))
    for rtag, rids in sorted(room_kinds.items()):
        if rtag in ("hallway", "landing"):
            continue
        det = "the" if len(rids) == 1 else article(rtag)
        out.append(Goal(("room", rtag), [f"go to {det} {rtag}"], rids))
        levels = sorted({house.rooms[r][3] for r in rids})
        if len(levels) > 1:
            for level in levels:
                sub = [r for r in rids if house.rooms[r][3] == level]
                det = "the" if len(sub) == 1 else article(rtag)
                out.append(Goal(("room-on", rtag, level),
                                [f"go to {det} {rtag} {house.floor_phrase(level)}"], sub))
    for need, (_, say) in sorted(NEEDS.items()):
        if need in by_need:
            out.append(Goal(("need", need), say[:TUNED_PHRASINGS], by_need[need],
                            held=say[TUNED_PHRASINGS:]))
    return out


def searching_text(rng, goal, held):
    """A one-goal request: the goal's phrasing, or for an object its whereabouts."""
    say = rng.choice(goal.phrasings(held))
    if goal.key[0] == "need":
        return say[0].upper() + say[1:]
    if goal.key[0] in ("tag", "tag-in") and rng.random() < 0.3:
        return "where is " + goal.say[0].split(" ", 1)[1] + "?"
    return rng.choice([say, f"please {say}", f"could you {say}?"])


def planning_text(rng, gs, held):
    parts = [rng.choice(g.phrasings(held)) for g in gs]
    if len(parts) == 2:
        forms = ["{0}, then {1}", "{0} and after that {1}", "first {0}, then {1}",
                 "{0}; when you are done, {1}"]
    elif len(parts) == 3:
        forms = ["first {0}, then {1}, and finally {2}", "{0}, then {1}, then {2}",
                 "{0}, after that {1}, and last {2}"]
    else:
        forms = ["first {0}, then {1}, after that {2}, and finally {3}",
                 "{0}, then {1}, then {2} and finally {3}"]
    text = rng.choice(forms).format(*parts)
    return text[0].upper() + text[1:]


def held_out(house, number):
    """Whether task `number` (1-based, per kind) of `house` is in the held-out split: every
    task of a held-out house, and every third task of the others."""
    return house.name in HELD_OUT_HOUSES or number % 3 == 0


def tasks(house, seed):
    rng = random.Random(seed)
    pool = goals(house)
    rooms = sorted(house.rooms)
    needs = [g for g in pool if g.key[0] == "need"]
    # searching: needs said in everyday words, and named targets favouring ambiguity
    # (several targets) but keeping some single ones
    search = (needs * 4 + [g for g in pool if len(g.group) >= 2] * 3
              + [g for g in pool if len(g.group) == 1])
    out, seen = [], set()
    while len(out) < SEARCHING:
        g = rng.choice(search)
        if g.key in seen:
            continue
        seen.add(g.key)
        held = held_out(house, len(out) + 1)
        out.append(("searching", searching_text(rng, g, held), [g], held))
    # planning: needs are what people mostly ask for in sequence
    planning_pool = needs * 8 + pool
    while len(out) < SEARCHING + PLANNING:
        n = rng.choice([2, 2, 3, 3, 4])
        gs = [rng.choice(planning_pool) for _ in range(n)]
        if len({tuple(g.group) for g in gs}) < n:
            continue
        held = held_out(house, len(out) + 1 - SEARCHING)
        out.append(("planning", planning_text(rng, gs, held), gs, held))
    result, counts = [], {"semantic": 0, "physical": 0, "both": 0}
    for i, (kind, text, gs, held) in enumerate(out):
        number = i + 1 if kind == "searching" else i + 1 - SEARCHING
        task = {"id": f"{house.name}-{kind[0]}{number:02d}", "kind": kind,
                "split": "held_out" if held else "tuned",
                "instruction": text, "start_room": rng.choice(rooms),
                "accepted": [g.group for g in gs]}
        inject(house, task, i, counts)
        result.append(task)
    for number in range(1, UNSERVABLE_TASKS + 1):
        held = held_out(house, number)
        phrasings = UNSERVABLE[TUNED_PHRASINGS:] if held else UNSERVABLE[:TUNED_PHRASINGS]
        text = rng.choice(phrasings)
        result.append({"id": f"{house.name}-u{number:02d}", "kind": "unservable",
                       "split": "held_out" if held else "tuned",
                       "instruction": text[0].upper() + text[1:],
                       "start_room": rng.choice(rooms), "accepted": []})
    return result


def shares_no_label_word(house, task):
    """Whether the instruction says no word of any accepted object's or room's label."""
    words = set(re.findall(r"[a-z0-9]+", task["instruction"].lower()))
    for group in task["accepted"]:
        for node in group:
            if node in house.objects:
                tag = label(house.name, house.objects[node][0])
            else:
                tag = label(house.name, ROOM_TAGS[house.rooms[node][1]], rooms=True)
            for w in re.findall(r"[a-z0-9]+", tag.lower()):
                if w in words or w + "s" in words:
                    return False
    return True


def label_only(doc):
    """A copy of house document `doc` as a builder outputs it: no affordances, no
    descriptions (objects carry their label, position and size)."""
    doc = json.loads(json.dumps(doc))
    for fl in doc["root"]["floors"]:
        for r in fl["rooms"]:
            r.pop("description", None)
            r.pop("affordances", None)
            for o in r["objects"]:
                o.pop("description", None)
                o.pop("affordances", None)
    return doc


def nearest(house, start, group):
    """The accepted node of `group` with the shortest route from `start` (ties: id order),
    and the rooms of that route."""
    routes = [(house.route(start, house.room_of(n)), n) for n in group]
    (_, rooms), node = min(routes, key=lambda r: r[0][0])
    return node, rooms


def inject(house, task, i, counts):
    """Adds failures to task `i` so that about a third of the tasks so far have each kind
    (`counts` of semantic, physical and both so far) and some both; a blocked passage is
    kept only if every goal still has an accepted target reachable in the real world."""
    start, first = task["start_room"], task["accepted"][0]
    objects = [n for n in first if n in house.objects]
    semantic = len(objects) == len(first) >= 2 and counts["semantic"] * 3 <= i
    if semantic:
        missing = nearest(house, start, first)[0]
        task["semantic_failure"] = {"missing": missing}
        counts["semantic"] += 1
    if counts["physical"] * 3 <= i and (not semantic or counts["both"] * 8 <= i):
        missing = task.get("semantic_failure", {}).get("missing")
        remaining = [n for n in first if n != missing]
        _, path = nearest(house, start, remaining)
        for a, b in zip(path, path[1:]):
            if reachable(house, task, missing, [[a, b]]):
                task["physical_failure"] = {"blocked": [[a, b]]}
                counts["physical"] += 1
                counts["both"] += semantic
                break
    if not reachable(house, task, task.get("semantic_failure", {}).get("missing"),
                     task.get("physical_failure", {}).get("blocked", [])):
        raise ValueError(f"{task['id']}: a goal has no reachable accepted target")


def reachable(house, task, missing, blocked):
    """Whether every goal keeps an accepted target reachable from the start room."""
    open_rooms = house.bfs(task["start_room"], blocked)
    return all(any(n != missing and house.room_of(n) in open_rooms for n in group)
               for group in task["accepted"])


def summary(name, house):
    doors = len(house.passages)
    floors = len(house.levels)
    return f"| {name} | {floors} | {len(house.rooms)} | {len(house.objects)} | {doors} |"


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, default=HERE,
                        help="directory to write houses/ and tasks/ under")
    out = parser.parse_args().out
    for sub in ("houses", "labels", "tasks"):
        (out / sub).mkdir(parents=True, exist_ok=True)
    print("| house | floors | rooms | objects | passages |")
    print("|---|---|---|---|---|")
    counts = {}
    for seed, (name, make) in enumerate(sorted(HOUSES.items())):
        doc, house = make()
        write(out / "houses" / f"{name}.json", doc, indent=1)
        write(out / "labels" / f"{name}.json", label_only(doc), indent=1)
        house_tasks = tasks(house, 1000 + seed)
        write(out / "tasks" / f"{name}.json",
              {"house": f"{name}.json", "tasks": house_tasks}, indent=1)
        print(summary(name, house))
        for t in house_tasks:
            key = (t["split"], t["kind"])
            n, free = counts.get(key, (0, 0))
            counts[key] = (n + 1, free + (t["kind"] != "unservable"
                                          and shares_no_label_word(house, t)))
    print()
    print("| split | kind | tasks | sharing no word with an accepted label |")
    print("|---|---|---|---|")
    for (split, kind), (n, free) in sorted(counts.items()):
        print(f"| {split} | {kind} | {n} | {free} |")


if __name__ == "__main__":
    main()
