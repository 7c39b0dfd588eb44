#!/usr/bin/env python3
"""Self-test for scripts/vcan-vm: one CAN frame round trip over vcan0.

Uses only Python's built-in SocketCAN support: two raw CAN sockets bound to the same
interface; vcan delivers a frame sent on one socket to every other socket on that
interface (not back to the sender unless CAN_RAW_RECV_OWN_MSGS is set). Sends a standard
and an extended frame, checks id, length and data, prints OK and exits 0.

    scripts/vcan-vm --selftest            # or: scripts/vcan-vm python3 scripts/vm/selftest.py
"""

import os
import socket
import struct
import sys

IFACE = os.environ.get("SERP_VCAN_IFACE", "vcan0")
# struct can_frame: u32 can_id, u8 len, u8 pad, u8 res0, u8 len8_dlc, u8 data[8]
CAN_FRAME = struct.Struct("=IB3x8s")


def open_bound():
    sock = socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW)
    sock.bind((IFACE,))
    sock.settimeout(5.0)
    return sock


def round_trip(tx, rx, can_id, data):
    tx.send(CAN_FRAME.pack(can_id, len(data), data.ljust(8, b"\0")))
    got_id, got_len, got_data = CAN_FRAME.unpack(rx.recv(CAN_FRAME.size))
    got = got_data[:got_len]
    assert (got_id, got) == (can_id, data), (
        f"sent id={can_id:#x} data={data.hex()}, got id={got_id:#x} data={got.hex()}"
    )
    print(f"selftest: {IFACE}: id {can_id & socket.CAN_EFF_MASK:#x} data {data.hex()} round trip ok")


def main():
    print(f"selftest: kernel {os.uname().release}, python {sys.version.split()[0]} "
          f"({sys.executable}), SERP_VCAN={os.environ.get('SERP_VCAN')}")
    tx, rx = open_bound(), open_bound()
    with tx, rx:
        round_trip(tx, rx, 0x123, bytes([0xDE, 0xAD, 0xBE, 0xEF, 1, 2, 3, 4]))
        round_trip(tx, rx, 0x1ABCDE5 | socket.CAN_EFF_FLAG, b"\x42")
        # The sender must not see its own frames (default CAN_RAW_RECV_OWN_MSGS=0).
        tx.setblocking(False)
        try:
            tx.recv(CAN_FRAME.size)
        except BlockingIOError:
            pass
        else:
            raise AssertionError("sender received its own frame")
    print("OK")


if __name__ == "__main__":
    main()
