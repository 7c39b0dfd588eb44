#!/usr/bin/env python3
"""Checks the files in udev/ without installing anything on the machine.

    python3 udev/check.py [--fetch-udev]

1. lint:     every rule line of the *.rules files is a comma-separated list of KEY op "value"
             pairs with a known key and an operator that key accepts; GOTO targets exist;
             USB ids are 4 lower-case hex digits; literal interface names fit in 15 characters.
2. unit:     `systemd-analyze verify serpd.service`, with a stub /usr/local/bin/serpd bound in a
             private mount namespace (the real binary is not built yet).
3. network:  systemd-networkd parses 80-serp-can.network in private mount and network
             namespaces; any warning about the file fails the step.
4. udev:     the real udev rule engine (`udevadm test`) runs both rules files against a fake
             sysfs (candleLight, two-channel PEAK, a foreign CAN adapter, a Cube Orange with two
             CDC ports, a generic STM32 port, a 1209:5740 board) and the resulting interface names
             and /dev/ttyFC0 links are compared with what the rules promise. Needs udevadm: the
             machine's, $UDEVADM, or with --fetch-udev Debian's udev package unpacked under
             /tmp (`apt-get download`, nothing installed).

Steps 2-4 need root (namespaces) and are skipped, not failed, when a tool is missing.
Exit status: 0 if no step failed, 1 otherwise.
"""

import argparse
import glob
import os
import re
import shutil
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
RULES = sorted(glob.glob(os.path.join(HERE, "*.rules")))
NETWORK = os.path.join(HERE, "80-serp-can.network")
UNIT = os.path.join(HERE, "serpd.service")

# udev(7): keys that only match, keys that only assign, keys that do both.
MATCH_ONLY = {"ACTION", "DEVPATH", "KERNEL", "KERNELS", "SUBSYSTEM", "SUBSYSTEMS", "DRIVER",
              "DRIVERS", "ATTRS", "TAGS", "TEST", "PROGRAM", "RESULT", "CONST"}
ASSIGN_ONLY = {"OWNER", "GROUP", "MODE", "RUN", "LABEL", "GOTO", "OPTIONS", "SECLABEL",
               "IMPORT", "WAIT_FOR"}
BOTH = {"NAME", "SYMLINK", "ENV", "ATTR", "SYSCTL", "TAG"}
WITH_ATTR = {"ATTR", "ATTRS", "ENV", "SYSCTL", "TEST", "IMPORT", "RUN", "SECLABEL", "CONST"}
TOKEN = re.compile(r'\s*([A-Z_]+)(?:\{([^}]*)\})?\s*(==|!=|\+=|-=|:=|=)\s*"((?:[^"\\]|\\.)*)"\s*')


def lint_rules(path):
    """Returns a list of problems in one rules file."""
    problems, labels, gotos = [], set(), []
    with open(path, encoding="utf-8") as f:
        lines = f.read().split("\n")
    for number, line in enumerate(lines, 1):
        stripped = line.strip()
        if not stripped or stripped.startswith("#"):
            continue
        where = f"{os.path.basename(path)}:{number}"
        if stripped.endswith("\\"):
            problems.append(f"{where}: line continuation (keep each rule on one line here)")
            continue
        pos, assigns = 0, 0
        while pos < len(stripped):
            m = TOKEN.match(stripped, pos)
            if not m:
                problems.append(f"{where}: cannot parse from column {pos + 1}: {stripped[pos:]!r}")
                break
            key, attr, op, value = m.groups()
            pos = m.end()
            if key not in MATCH_ONLY | ASSIGN_ONLY | BOTH:
                problems.append(f"{where}: unknown key {key}")
            if (attr is not None) != (key in WITH_ATTR) and key not in {"IMPORT", "RUN", "TEST"}:
                problems.append(f"{where}: {key} {'needs' if attr is None else 'takes no'} {{...}}")
            is_match = op in ("==", "!=")
            if key in MATCH_ONLY and not is_match:
                problems.append(f"{where}: {key} only matches (== or !=), got {op}")
            if key in ASSIGN_ONLY and is_match:
                problems.append(f"{where}: {key} only assigns, got {op}")
            if key in ("LABEL", "GOTO") and op != "=":
                problems.append(f"{where}: {key} takes =, got {op}")
            if not is_match:
                assigns += 1
            if key == "LABEL":
                labels.add(value)
            if key == "GOTO":
                gotos.append((where, value))
            if key == "ATTRS" and attr in ("idVendor", "idProduct") and not re.fullmatch(
                    r"[0-9a-f]{4}", value):
                problems.append(f"{where}: {attr} {value!r} is not 4 lower-case hex digits")
            if key == "NAME" and not is_match and "$" not in value and len(value) > 15:
                problems.append(f"{where}: interface name {value!r} is longer than 15")
            if pos < len(stripped):
                if stripped[pos] != ",":
                    problems.append(f"{where}: expected a comma at column {pos + 1}")
                    break
                pos += 1
        if assigns == 0:
            problems.append(f"{where}: rule only matches, it does nothing")
    for where, target in gotos:
        if target not in labels:
            problems.append(f"{where}: GOTO {target!r} has no LABEL in this file")
    return problems


def step_lint():
    problems = [p for path in RULES for p in lint_rules(path)]
    for p in problems:
        print("   ", p)
    return "FAIL" if problems else "PASS", f"{len(RULES)} rules files"


def can_unshare():
    return os.geteuid() == 0 and shutil.which("unshare") is not None


def run_in_namespaces(script, net=False, timeout=60):
    """Runs a shell script in a private mount (and network) namespace; returns its output."""
    cmd = ["unshare", "-m", "--propagation", "private"] + (["-n"] if net else []) + \
          ["sh", "-c", script]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    return out.returncode, out.stdout + out.stderr


def step_unit():
    if not shutil.which("systemd-analyze"):
        return "SKIP", "no systemd-analyze"
    if not can_unshare():
        out = subprocess.run(["systemd-analyze", "verify", UNIT], capture_output=True, text=True)
        text = (out.stdout + out.stderr).strip()
        print("   ", text or "(no output)")
        only_binary = all("serpd is not executable" in l for l in text.splitlines() if l)
        return ("PASS" if only_binary else "FAIL"), "without a stub binary (not root)"
    with tempfile.TemporaryDirectory() as stub:
        with open(os.path.join(stub, "serpd"), "w") as f:
            f.write("#!/bin/sh\nexit 0\n")
        os.chmod(os.path.join(stub, "serpd"), 0o755)
        rc, text = run_in_namespaces(
            f"mount --bind {stub} /usr/local/bin && systemd-analyze verify {UNIT}")
    text = text.strip()
    if text:
        print("   ", text.replace("\n", "\n    "))
    return ("PASS" if rc == 0 and not text else "FAIL"), "systemd-analyze verify, stub binary"


def step_network():
    networkd = next((p for p in ("/lib/systemd/systemd-networkd",
                                 "/usr/lib/systemd/systemd-networkd")
                     if os.path.exists(p)), None)
    if not networkd:
        return "SKIP", "no systemd-networkd"
    if not can_unshare():
        return "SKIP", "needs root for namespaces"
    name = os.path.basename(NETWORK)
    rc, text = run_in_namespaces(
        "mount -t tmpfs tmpfs /run && mkdir -p /run/systemd/network && "
        f"cp {NETWORK} /run/systemd/network/ && "
        f"SYSTEMD_LOG_LEVEL=debug SYSTEMD_LOG_TARGET=console timeout 4 {networkd}; true",
        net=True)
    if "Enumeration completed" not in text:
        print("   ", text.strip().replace("\n", "\n    ")[-2000:])
        return "FAIL", "networkd did not start"
    complaints = [l for l in text.splitlines() if name in l]
    for l in complaints:
        print("   ", l)
    return ("FAIL" if complaints else "PASS"), f"systemd-networkd parsed {name}"


def find_udevadm(fetch):
    for candidate in (os.environ.get("UDEVADM"), shutil.which("udevadm")):
        if candidate and os.path.exists(candidate):
            return candidate, None
    cache = "/tmp/serp-udev-check"
    udevadm = os.path.join(cache, "root/bin/udevadm")
    if not os.path.exists(udevadm) and fetch:
        os.makedirs(cache, exist_ok=True)
        subprocess.run(["apt-get", "download", "udev"], cwd=cache, check=True,
                       capture_output=True)
        deb = sorted(glob.glob(os.path.join(cache, "udev_*.deb")))[-1]
        subprocess.run(["dpkg", "-x", deb, os.path.join(cache, "root")], check=True)
    if os.path.exists(udevadm):
        return udevadm, os.path.join(cache, "root")
    return None, None


# Fake devices: (sysfs class path, expected result). None = no rename / no ttyFC0.
FAKE_EXPECT = [
    ("/sys/class/net/can0", "NAME can_agilex"),      # candleLight 1d50:606f
    ("/sys/class/net/can1", "NAME can_agilex"),      # PCAN-USB Pro FD, channel 0
    ("/sys/class/net/can2", None),                   # the same adapter, channel 1
    ("/sys/class/net/can3", None),                   # a foreign CAN adapter (Kvaser)
    ("/sys/class/tty/ttyACM0", "LINK ttyFC0"),       # Cube Orange if00
    ("/sys/class/tty/ttyACM1", None),                # Cube Orange if02
    ("/sys/class/tty/ttyACM2", None),                # generic STM32 0483:5740
    ("/sys/class/tty/ttyACM3", "LINK ttyFC0"),       # ArduPilot 1209:5740 (Pixhawk 6X)
]

FAKE_SYSFS = r'''
import os, sys
root = sys.argv[1]
def w(path, text):
    os.makedirs(os.path.dirname(root + path), exist_ok=True)
    with open(root + path, "w") as f:
        f.write(text + "\n")
def ln(path, target):
    os.makedirs(os.path.dirname(root + path), exist_ok=True)
    os.symlink(target, root + path)
for x in ["/bus/usb/drivers/usb", "/bus/usb/drivers/gs_usb", "/bus/usb/drivers/peak_usb",
          "/bus/usb/drivers/kvaser_usb", "/bus/usb/drivers/cdc_acm", "/class/net", "/class/tty"]:
    os.makedirs(root + x, exist_ok=True)
HUB = "/devices/usbhost/usb1"
w(HUB + "/uevent", "DEVTYPE=usb_device\nDRIVER=usb")
ln(HUB + "/subsystem", "/sys/bus/usb")
def usb_device(port, vid, pid, serial, product):
    dev = HUB + "/" + port
    w(dev + "/uevent", "DEVTYPE=usb_device\nDRIVER=usb\nPRODUCT=%s/%s/0" % (vid, pid))
    ln(dev + "/subsystem", "/sys/bus/usb")
    ln(dev + "/driver", "/sys/bus/usb/drivers/usb")
    attrs = dict(idVendor=vid, idProduct=pid, bcdDevice="0100", bDeviceClass="00",
                 manufacturer="fake", product=product)
    if serial:
        attrs["serial"] = serial
    for a, v in attrs.items():
        w(dev + "/" + a, v)
    return dev
def usb_intf(dev, port, num, cls, driver):
    intf = "%s/%s:1.%d" % (dev, port, num)
    w(intf + "/uevent", "DEVTYPE=usb_interface\nDRIVER=" + driver)
    ln(intf + "/subsystem", "/sys/bus/usb")
    ln(intf + "/driver", "/sys/bus/usb/drivers/" + driver)
    for a, v in dict(bInterfaceNumber="%02x" % num, bInterfaceClass=cls, bInterfaceSubClass="00",
                     bInterfaceProtocol="00").items():
        w(intf + "/" + a, v)
    return intf
def netdev(intf, name, ifindex, dev_port="0"):
    n = intf + "/net/" + name
    w(n + "/uevent", "INTERFACE=%s\nIFINDEX=%d" % (name, ifindex))
    ln(n + "/subsystem", "/sys/class/net")
    for a, v in dict(type="280", dev_port=dev_port, dev_id="0x0", ifindex=str(ifindex),
                     name_assign_type="1", addr_assign_type="0").items():
        w(n + "/" + a, v)
    ln("/class/net/" + name, "/sys" + n)
def tty(intf, name, minor):
    t = intf + "/tty/" + name
    w(t + "/uevent", "MAJOR=166\nMINOR=%d\nDEVNAME=%s" % (minor, name))
    w(t + "/dev", "166:%d" % minor)
    ln(t + "/subsystem", "/sys/class/tty")
    ln("/class/tty/" + name, "/sys" + t)
dev = usb_device("1-1", "1d50", "606f", "004A00385246501020333652", "candleLight")
netdev(usb_intf(dev, "1-1", 0, "ff", "gs_usb"), "can0", 101)
dev = usb_device("1-2", "0c72", "0011", None, "PCAN-USB Pro FD")
intf = usb_intf(dev, "1-2", 0, "00", "peak_usb")
netdev(intf, "can1", 102)
netdev(intf, "can2", 103, dev_port="1")
dev = usb_device("1-3", "0bfd", "0111", "12345", "Kvaser Leaf")
netdev(usb_intf(dev, "1-3", 0, "ff", "kvaser_usb"), "can3", 104)
dev = usb_device("1-4", "2dae", "1016", "3E0031000B51353233343932", "CubeOrange")
tty(usb_intf(dev, "1-4", 0, "02", "cdc_acm"), "ttyACM0", 0)
tty(usb_intf(dev, "1-4", 2, "02", "cdc_acm"), "ttyACM1", 1)
dev = usb_device("1-5", "0483", "5740", "ABC", "STM32 Virtual ComPort")
tty(usb_intf(dev, "1-5", 0, "02", "cdc_acm"), "ttyACM2", 2)
dev = usb_device("1-6", "1209", "5740", "2D0047001951333036383538", "Pixhawk6X")
tty(usb_intf(dev, "1-6", 0, "02", "cdc_acm"), "ttyACM3", 3)
'''


def step_udev(fetch):
    if not can_unshare():
        return "SKIP", "needs root for namespaces"
    udevadm, pkg = find_udevadm(fetch)
    if not udevadm:
        return "SKIP", "no udevadm (install udev, set $UDEVADM, or pass --fetch-udev)"
    # The distribution's rules (60-serial.rules sets ID_USB_INTERFACE_NUM, 75-net-description
    # runs usb_id) must run before ours, as they do on a robot.
    if pkg is None:
        root = os.path.dirname(os.path.dirname(os.path.realpath(udevadm)))
        pkg = root if os.path.isdir(os.path.join(root, "lib/udev/rules.d")) else None
    candidates = ([os.path.join(pkg, "lib/udev/rules.d")] if pkg else []) + \
        ["/usr/lib/udev/rules.d", "/lib/udev/rules.d"]
    system_rules = next((d for d in candidates
                         if os.path.exists(os.path.join(d, "60-serial.rules"))), None)
    if system_rules is None:
        return "SKIP", "no 60-serial.rules next to udevadm or in /usr/lib/udev/rules.d"
    with tempfile.TemporaryDirectory() as work:
        rules_dir = os.path.join(work, "rules.d")
        os.makedirs(rules_dir)
        for r in glob.glob(os.path.join(system_rules, "*.rules")) + RULES:
            shutil.copy(r, rules_dir)
        with open(os.path.join(work, "fakesys.py"), "w") as f:
            f.write(FAKE_SYSFS)
        tests = " ".join(
            f'echo "=== {p}"; SYSTEMD_DEVICE_VERIFY_SYSFS=0 {udevadm} test --action=add {p} 2>&1;'
            for p, _ in FAKE_EXPECT)
        # Private mount and network namespaces: the fake /sys, /run and rules directory are
        # seen only here, and the rename that `udevadm test` attempts cannot reach a real link.
        rc, text = run_in_namespaces(
            f"mount --bind {rules_dir} /lib/udev/rules.d && mount -t tmpfs tmpfs /run && "
            f"mount -t tmpfs tmpfs /sys && {sys.executable} {work}/fakesys.py /sys && {tests}",
            net=True, timeout=120)
    sections = dict((s.split("\n", 1)[0].strip(), s) for s in text.split("=== ")[1:])
    failed = 0
    ours = ("80-serp-can.rules", "81-serp-flight-controller.rules")
    for path, expect in FAKE_EXPECT:
        out = sections.get(path, "")
        if not out:
            print(f"    {path}: no output")
            failed += 1
            continue
        complaints = [l for l in out.splitlines()
                      if any(f in l for f in ours)
                      and re.search(r"[Ii]nvalid|[Uu]nknown|[Ff]ailed", l)]
        names = re.findall(r"serp-can\.rules:\d+ NAME '([^']+)'", out)
        links = re.findall(r"serp-flight-controller\.rules:\d+ LINK '([^']+)'", out)
        got = (f"NAME {names[-1]}" if names else None) or (f"LINK {links[-1]}" if links else None)
        ok = got == expect and not complaints
        failed += not ok
        note = "" if ok else f"  (expected {expect or 'untouched'})"
        print(f"    {path}: {got or 'untouched'}{note}")
        for l in complaints:
            print("      ", l)
    version = subprocess.run([udevadm, "--version"], capture_output=True, text=True).stdout.strip()
    return ("FAIL" if failed else "PASS"), f"udevadm {version} on a fake sysfs"


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--fetch-udev", action="store_true",
                        help="apt-get download udev into /tmp when no udevadm is installed")
    args = parser.parse_args()
    results = []
    for name, step in (("lint", step_lint), ("unit", step_unit), ("network", step_network),
                       ("udev", lambda: step_udev(args.fetch_udev))):
        print(f"[{name}]")
        try:
            status, note = step()
        except (OSError, subprocess.SubprocessError) as e:
            status, note = "FAIL", str(e)
        print(f"  {status}: {note}")
        results.append(status)
    passed, failed, skipped = (results.count(s) for s in ("PASS", "FAIL", "SKIP"))
    print(f"{passed} passed, {failed} failed, {skipped} skipped")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
