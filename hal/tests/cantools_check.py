#!/usr/bin/env python3
"""Checks that cantools and serp_hal::agilex agree on AgileX v2 frames.

Usage: cantools_check.py DBC JSON

JSON is written by hal/tests/agilex_dbc.rs: {"frames": [{"id", "data" (hex), "sender",
"raw": {signal: int}, "signals": {signal: float}}]} where raw/signals are the codec's own
decoding of data. For every frame this script

  1. finds the DBC message by id and checks its sender and length;
  2. decodes data with cantools unscaled and compares every raw value exactly;
  3. decodes data with cantools scaled and compares every physical value within 1e-9;
  4. encodes the codec's physical values with cantools and compares the bytes.

Step 4 is sound although cantools rounds where the codec truncates: the codec's decoded
values are exact multiples of the signal factor, where both rules agree.

It also checks that the DBC's nodes are HOST and BASE and that every DBC message was
exercised. Prints a summary; exits 0 if all agree, 1 on any mismatch, 2 on bad usage or a
missing cantools.
"""

import json
import sys

TOLERANCE = 1e-9
MAX_REPORTED = 20


def load_cantools():
    try:
        import cantools  # noqa: PLC0415 (import here to report its absence clearly)
    except ImportError:
        print(
            "cantools_check: the Python package cantools is missing: "
            "run ./scripts/test, which installs it (python3 -m pip install cantools)",
            file=sys.stderr,
        )
        sys.exit(2)
    return cantools


def check_frame(db, frame):
    """Returns a list of mismatch descriptions for one frame (empty if all agree)."""
    frame_id, data = frame["id"], bytes.fromhex(frame["data"])
    where = f"id {frame_id:#05x} data {frame['data']}"
    try:
        msg = db.get_message_by_frame_id(frame_id)
    except KeyError:
        return [f"{where}: no message with this id in the DBC"]
    problems = []
    if msg.senders != [frame["sender"]]:
        problems.append(f"{where}: DBC sender {msg.senders}, codec says {frame['sender']}")
    if msg.length != len(data):
        problems.append(f"{where}: DBC length {msg.length}, codec sent {len(data)} bytes")
        return problems
    problems += compare(msg, data, frame["raw"], where, scaling=False)
    problems += compare(msg, data, frame["signals"], where, scaling=True)
    problems += compare_encoding(msg, data, frame["signals"], where)
    return problems


def compare(msg, data, ours, where, scaling):
    """Signals as cantools decodes them (raw integers, or scaled physical values within
    TOLERANCE) against the codec's."""
    theirs = msg.decode(data, decode_choices=False, scaling=scaling)
    if set(theirs) != set(ours):
        return [f"{where}: DBC signals {sorted(theirs)}, codec signals {sorted(ours)}"]
    kind = "" if scaling else "raw "
    differ = (lambda a, b: abs(a - b) > TOLERANCE) if scaling else (lambda a, b: a != b)
    return [
        f"{where}: {kind}{name}: cantools {theirs[name]!r}, codec {value!r}"
        for name, value in ours.items()
        if differ(theirs[name], value)
    ]


def compare_encoding(msg, data, ours, where):
    try:
        encoded = msg.encode(ours, scaling=True, padding=False, strict=True)
    except Exception as err:  # cantools raises several types for out-of-range values
        return [f"{where}: cantools cannot encode the codec's values {ours}: {err}"]
    if bytes(encoded) != data:
        return [f"{where}: cantools encodes the codec's values as {bytes(encoded).hex()}"]
    return []


def check_database(db, frames):
    problems = []
    nodes = sorted(node.name for node in db.nodes)
    if nodes != ["BASE", "HOST"]:
        problems.append(f"DBC nodes are {nodes}, expected BASE and HOST")
    seen = {frame["id"] for frame in frames}
    for msg in db.messages:
        if msg.frame_id not in seen:
            problems.append(f"DBC message {msg.name} ({msg.frame_id:#05x}) was never exercised")
    return problems


def main(argv):
    if len(argv) != 3:
        print("usage: cantools_check.py DBC JSON", file=sys.stderr)
        return 2
    cantools = load_cantools()
    try:
        db = cantools.database.load_file(argv[1], strict=True)
    except Exception as err:  # parse and strict-check errors have several types
        print(f"cantools_check: cannot load {argv[1]} with strict=True: {err}")
        return 1
    with open(argv[2], encoding="utf-8") as f:
        frames = json.load(f)["frames"]
    problems = check_database(db, frames)
    signals = 0
    for frame in frames:
        problems += check_frame(db, frame)
        signals += len(frame["signals"])
    for problem in problems[:MAX_REPORTED]:
        print(f"MISMATCH {problem}")
    if len(problems) > MAX_REPORTED:
        print(f"... and {len(problems) - MAX_REPORTED} more")
    kinds = len({frame["id"] for frame in frames})
    print(
        f"cantools_check: {len(frames)} frames of {kinds} message types, {signals} signals "
        f"(cantools {cantools.__version__}): {len(problems)} mismatches"
    )
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
