#!/usr/bin/env python3
"""A scripted ground station for serp's end-to-end tests, built on pymavlink (PyPI).

It listens with `udpin:127.0.0.1:PORT` (serpd sends to it with `udpout:`), or with a second
argument `out` connects `udpout:127.0.0.1:PORT` (serpd listens with `udpin:`); a third, a
signing key in hex, makes it sign from its first message. It sends a GCS
HEARTBEAT every second (unless silenced), records everything serpd sends, and executes one
JSON command per stdin line, answering with one JSON line on stdout. The Rust test decides
what to check; this script only acts and reports.

Commands (`op` and its fields):
  wait_heartbeat timeout            -> heartbeat fields
  params timeout                    -> count, indices, values of a full PARAM_REQUEST_LIST
  set name value [type] timeout     -> the PARAM_VALUE echoed after a PARAM_SET
  goal x y [mask] [frame]           -> whether POSITION_TARGET_LOCAL_NED echoed it (x north, y east)
  command cmd p1 p2 [target_system] -> COMMAND_ACK result (null if none within 1 s), rtt_ms
  wait_text contains timeout [since]-> first STATUSTEXT containing the text (index, text)
  texts                             -> every STATUSTEXT so far
  silence on                        -> stop/resume our heartbeats
  garbage                           -> random bytes, bad CRC, wrong targets; counts sent
  raw hex                           -> sends the bytes as one datagram
  address                           -> serpd's address as this station sees it
  sign key                          -> MAVLink 2 signing with the key (hex) from now on
  replay index                      -> re-sends a datagram this station sent (default: the last)
  sent_count                        -> how many datagrams this station has sent
  find_sent command p1              -> index of the last COMMAND_LONG sent with command and p1
  position timeout                  -> latest GLOBAL_POSITION_INT, LOCAL_POSITION_NED, HOME_POSITION
  stranger port [system]            -> a second station (system 77) sending from its own port
                                       to serpd (udpout), unsigned; the stranger_* ops drive it
  stranger_command cmd p1 p2        -> COMMAND_ACK result the stranger got (null: none in 1 s)
  stranger_set name value           -> the PARAM_VALUE echo the stranger got (null: none)
  stranger_goal x y                 -> whether the stranger got a POSITION_TARGET echo
  stranger_beats seconds rate       -> GCS heartbeats and garbage from the stranger; what it received
  quit
"""
import json
import math
import os
import random
import sys
import threading
import time

# MAVLink 2 from the first message (signing needs it); pymavlink otherwise starts with 1.
os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402

mav = mavutil.mavlink


class Gcs:
    def __init__(self, port, mode="in"):
        self.conn = mavutil.mavlink_connection(
            f"udp{mode}:127.0.0.1:{port}", source_system=255, source_component=190
        )
        self.port = port
        self.mode = mode
        self.sent = []
        write = self.conn.write

        def recording_write(buf):
            self.sent.append(bytes(buf))
            write(buf)

        self.conn.write = recording_write
        self.positions = {}
        self.stranger = None
        self.commands_sent = []  # (index into self.sent, command, param1)
        self.lock = threading.Lock()
        self.send_lock = threading.Lock()
        self.texts = []
        self.param_values = []  # (time, msg)
        self.acks = []
        self.targets = []
        self.heartbeats = []
        self.silent = False
        self.running = True
        threading.Thread(target=self.receive, daemon=True).start()
        threading.Thread(target=self.beat, daemon=True).start()

    def receive(self):
        while self.running:
            msg = self.conn.recv_match(blocking=True, timeout=0.1)
            if msg is None:
                continue
            kind = msg.get_type()
            now = time.monotonic()
            with self.lock:
                if kind == "STATUSTEXT":
                    self.texts.append((now, msg.severity, msg.text))
                elif kind == "PARAM_VALUE":
                    self.param_values.append((now, msg))
                elif kind == "COMMAND_ACK":
                    self.acks.append((now, msg))
                elif kind == "POSITION_TARGET_LOCAL_NED":
                    self.targets.append((now, msg))
                elif kind == "HEARTBEAT":
                    self.heartbeats.append((now, msg))
                elif kind in ("GLOBAL_POSITION_INT", "LOCAL_POSITION_NED", "HOME_POSITION"):
                    self.positions[kind] = msg.to_dict()

    def beat(self):
        """1 Hz GCS heartbeats, the first as soon as serpd's address is known."""
        next_beat = 0.0
        while self.running:
            connected = self.mode == "out" or self.conn.clients
            if not self.silent and connected and time.monotonic() >= next_beat:
                with self.send_lock:
                    self.conn.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                next_beat = time.monotonic() + 1.0
            time.sleep(0.02)

    def wait(self, pick, timeout):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self.lock:
                found = pick()
            if found is not None:
                return found
            time.sleep(0.005)
        return None

    def target(self):
        t = self.conn.target_system or 1
        return t, self.conn.target_component or 1

    # --- commands -------------------------------------------------------------------------

    def op_wait_heartbeat(self, timeout=10.0):
        """The first heartbeat received after this request."""
        start = time.monotonic()
        hb = self.wait(
            lambda: self.heartbeats[-1][1] if self.heartbeats and self.heartbeats[-1][0] >= start else None,
            timeout,
        )
        if hb is None:
            return {"ok": False}
        return {
            "ok": True,
            "system": hb.get_srcSystem(),
            "component": hb.get_srcComponent(),
            "type": hb.type,
            "autopilot": hb.autopilot,
            "base_mode": hb.base_mode,
            "custom_mode": hb.custom_mode,
            "system_status": hb.system_status,
            "armed": bool(hb.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED),
            "count": len(self.heartbeats),
        }

    def op_params(self, timeout=10.0):
        start = time.monotonic()
        sys_id, comp = self.target()
        with self.send_lock:
            self.conn.mav.param_request_list_send(sys_id, comp)

        def complete():
            got = [m for t, m in self.param_values if t >= start]
            if got and len({m.param_index for m in got}) >= got[0].param_count:
                return got
            return None

        got = self.wait(complete, timeout) or [m for t, m in self.param_values if t >= start]
        return {
            "count": got[0].param_count if got else 0,
            "indices": sorted({m.param_index for m in got}),
            "values": {m.param_id: m.param_value for m in got},
            "received": len(got),
            "seconds": time.monotonic() - start,
        }

    def op_set(self, name, value, type=mav.MAV_PARAM_TYPE_REAL32, timeout=2.0):
        start = time.monotonic()
        sys_id, comp = self.target()
        value = float(value)
        with self.send_lock:
            self.conn.mav.param_set_send(sys_id, comp, name.encode(), value, type)
        echo = self.wait(
            lambda: next((m for t, m in self.param_values if t >= start and m.param_id == name), None),
            timeout,
        )
        return {"echo": None if echo is None else echo.param_value}

    def op_goal(self, x, y, mask=3580, frame=mav.MAV_FRAME_LOCAL_NED, timeout=1.0):
        start = time.monotonic()
        sys_id, comp = self.target()
        with self.send_lock:
            self.conn.mav.set_position_target_local_ned_send(
                0, sys_id, comp, frame, mask, float(x), float(y), 0, 0, 0, 0, 0, 0, 0, 0, 0
            )
        echo = self.wait(lambda: next((m for t, m in self.targets if t >= start), None), timeout)
        return {"echoed": echo is not None, "x": None if echo is None else echo.x}

    def op_command(self, cmd, p1=0.0, p2=0.0, target_system=None, timeout=1.0):
        start = time.monotonic()
        sys_id, comp = self.target()
        if target_system is not None:
            sys_id = target_system
        with self.send_lock:
            self.conn.mav.command_long_send(sys_id, comp, cmd, 0, float(p1), float(p2), 0, 0, 0, 0, 0)
            self.commands_sent.append((len(self.sent) - 1, cmd, float(p1)))
        ack = self.wait(
            lambda: next((m for t, m in self.acks if t >= start and m.command == cmd), None), timeout
        )
        return {
            "result": None if ack is None else ack.result,
            "rtt_ms": (time.monotonic() - start) * 1e3,
        }

    def op_wait_text(self, contains, timeout=5.0, since=0):
        def find():
            for i, (_, _, text) in enumerate(self.texts):
                if i >= since and contains in text:
                    return {"found": True, "index": i, "text": text}
            return None

        return self.wait(find, timeout) or {"found": False, "texts": [t for _, _, t in self.texts]}

    def op_texts(self):
        with self.lock:
            return {"texts": [t for _, _, t in self.texts]}

    def op_silence(self, on):
        self.silent = bool(on)
        return {"silent": self.silent}

    def op_garbage(self):
        sent = {"random": 0, "bad_crc": 0, "wrong_target": 0, "truncated": 0}
        sys_id, comp = self.target()
        rng = random.Random(7)
        with self.send_lock:
            for _ in range(200):
                n = rng.randrange(1, 300)
                data = bytes(rng.randrange(256) for _ in range(n))
                if rng.random() < 0.5:
                    data = b"\xfd" + data  # looks like a MAVLink 2 start
                self.conn.write(data)
                sent["random"] += 1
            for _ in range(20):
                msg = self.conn.mav.command_long_encode(
                    sys_id, comp, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 0, 0, 0, 0, 0, 0
                )
                packed = bytearray(msg.pack(self.conn.mav))
                packed[-1] ^= 0xFF  # a disarm with a broken CRC must not kill
                self.conn.write(bytes(packed))
                sent["bad_crc"] += 1
                self.conn.write(bytes(packed[: len(packed) // 2]))
                sent["truncated"] += 1
            for target in (42, 254):
                self.conn.mav.command_long_send(
                    target, comp, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 0, 0, 0, 0, 0, 0
                )
                self.conn.mav.command_long_send(
                    sys_id, 77, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 0, 0, 0, 0, 0, 0
                )
                self.conn.mav.param_set_send(target, comp, b"MPC_ETA", 3.0, mav.MAV_PARAM_TYPE_REAL32)
                sent["wrong_target"] += 3
            self.conn.mav.set_position_target_local_ned_send(
                0, sys_id, comp, mav.MAV_FRAME_LOCAL_NED, 3580, math.nan, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0
            )
        return sent


    # --- raw datagrams, signing, replays ----------------------------------------------------

    def op_raw(self, hex):
        with self.send_lock:
            self.conn.write(bytes.fromhex(hex))
        return {"sent": len(hex) // 2}

    def op_address(self):
        if self.mode == "out":
            return {"address": f"127.0.0.1:{self.port}"}
        alive = self.conn.clients_last_alive
        if not alive:
            return {"address": None}
        addr = max(alive.items(), key=lambda kv: kv[1])[0]
        return {"address": f"{addr[0]}:{addr[1]}"}

    def op_sign(self, key):
        with self.send_lock:
            self.conn.setup_signing(bytes.fromhex(key), sign_outgoing=True)
        return {"signing": True}

    def op_replay(self, index=-1):
        with self.send_lock:
            data = self.sent[index]
            self.conn.write(data)
        return {"replayed": len(data)}

    def op_find_sent(self, command, p1):
        """Index in the sent datagrams of the last COMMAND_LONG `command` with `p1`."""
        found = [i for i, c, p in self.commands_sent if c == command and p == float(p1)]
        return {"index": found[-1] if found else None}

    def op_sent_count(self):
        return {"count": len(self.sent)}

    def op_position(self, timeout=3.0):
        want = ("GLOBAL_POSITION_INT", "LOCAL_POSITION_NED", "HOME_POSITION")
        found = self.wait(lambda: dict(self.positions) if all(k in self.positions for k in want) else None, timeout)
        return {"positions": found or dict(self.positions)}

    # --- a second station on another port --------------------------------------------------

    def op_stranger(self, address, system=77):
        self.stranger = mavutil.mavlink_connection(
            f"udpout:{address}", source_system=system, source_component=1
        )
        return {"stranger": address}

    def stranger_wait(self, pick, timeout):
        got = []
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            msg = self.stranger.recv_match(blocking=True, timeout=0.05)
            if msg is None:
                continue
            got.append(msg)
            found = pick(msg)
            if found is not None:
                return found, got
        return None, got

    def op_stranger_command(self, cmd, p1=0.0, p2=0.0, timeout=1.0):
        self.stranger.mav.command_long_send(1, 1, cmd, 0, float(p1), float(p2), 0, 0, 0, 0, 0)
        ack, _ = self.stranger_wait(lambda m: m if m.get_type() == "COMMAND_ACK" and m.command == cmd else None, timeout)
        return {"result": None if ack is None else ack.result}

    def op_stranger_set(self, name, value, timeout=1.0):
        self.stranger.mav.param_set_send(1, 1, name.encode(), float(value), mav.MAV_PARAM_TYPE_REAL32)
        echo, _ = self.stranger_wait(lambda m: m if m.get_type() == "PARAM_VALUE" and m.param_id == name else None, timeout)
        return {"echo": None if echo is None else echo.param_value}

    def op_stranger_goal(self, x, y, timeout=1.0):
        self.stranger.mav.set_position_target_local_ned_send(
            0, 1, 1, mav.MAV_FRAME_LOCAL_NED, 3580, float(x), float(y), 0, 0, 0, 0, 0, 0, 0, 0, 0
        )
        echo, _ = self.stranger_wait(lambda m: m if m.get_type() == "POSITION_TARGET_LOCAL_NED" else None, timeout)
        return {"echoed": echo is not None}

    def op_stranger_beats(self, seconds=5.0, rate=20.0):
        """GCS heartbeats and a stray datagram per period; counts what came back by type."""
        received = {}
        deadline = time.monotonic() + seconds
        rng = random.Random(3)
        while time.monotonic() < deadline:
            self.stranger.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            self.stranger.write(bytes([0xFD, 0xFF, 0x00]) + bytes(rng.randrange(256) for _ in range(5)))
            _, got = self.stranger_wait(lambda m: None, 1.0 / rate)
            for m in got:
                received[m.get_type()] = received.get(m.get_type(), 0) + 1
        return {"received": received}


def main():
    mode = sys.argv[2] if len(sys.argv) > 2 else "in"
    gcs = Gcs(int(sys.argv[1]), mode)
    if len(sys.argv) > 3:
        gcs.op_sign(sys.argv[3])
    print(json.dumps({"ready": True}), flush=True)
    for line in sys.stdin:
        line = line.strip()
        if not line:
            continue
        request = json.loads(line)
        op = request.pop("op")
        if op == "quit":
            break
        try:
            reply = getattr(gcs, "op_" + op)(**request)
        except Exception as e:  # report, keep serving: the test decides
            reply = {"error": f"{type(e).__name__}: {e}"}
        reply["reply"] = op
        print(json.dumps(reply), flush=True)
    gcs.running = False


if __name__ == "__main__":
    main()
