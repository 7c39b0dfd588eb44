#!/usr/bin/env python3
"""pymavlink (PyPI) on the other side of serp-mavlink's framing and signing.

  pymavlink_peer.py sign KEY_HEX LINK_ID    -> one line of hex frames pymavlink signed:
                                               a COMMAND_LONG kill, a HEARTBEAT, then the kill again
                                               re-sent byte for byte (a replay)
  pymavlink_peer.py verify KEY_HEX          <- hex frames on stdin, one per line
                                            -> one JSON line per frame: type, signed, good/bad count
"""
import json
import os
import sys
import time

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402


def sign(key, link_id):
    mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    mav.signing.secret_key = key
    mav.signing.sign_outgoing = True
    mav.signing.link_id = link_id
    # pymavlink's own initial timestamp (setup_signing): now, in 10 µs since 2015-01-01.
    mav.signing.timestamp = int((time.time() - 1420070400) * 100_000)
    kill = mav.command_long_encode(1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 21196, 0, 0, 0, 0, 0)
    first = kill.pack(mav)
    beat = mav.heartbeat_encode(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0).pack(mav)
    print(" ".join(b.hex() for b in (first, beat, first)))


def verify(key):
    rx = mavlink.MAVLink(None)
    rx.signing.secret_key = key
    rx.signing.allow_unsigned_callback = lambda mav, msg_id: False
    for line in sys.stdin:
        line = line.strip()
        if not line:
            continue
        good, bad = rx.signing.goodsig_count, rx.signing.badsig_count
        try:
            msgs = rx.parse_buffer(bytes.fromhex(line)) or []
        except mavlink.MAVError as e:
            msgs = []
            print(json.dumps({"error": str(e)}), flush=True)
            continue
        print(json.dumps({
            "types": [m.get_type() for m in msgs],
            "good": rx.signing.goodsig_count - good,
            "bad": rx.signing.badsig_count - bad,
            "fields": [m.to_dict() for m in msgs],
        }), flush=True)


if __name__ == "__main__":
    key = bytes.fromhex(sys.argv[2])
    if sys.argv[1] == "sign":
        sign(key, int(sys.argv[3]))
    else:
        verify(key)
