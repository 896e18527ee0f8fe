#!/usr/bin/env python3
"""python-canopen, a CiA 301 master written by others, against one simulated
drive (tests/examples/drive_stdio.rs) over a python-can bus on pipes.

    cargo build -p shoulder-tests --example drive_stdio
    pip install canopen            # python-canopen and python-can
    python3 can/python_canopen_check.py [target/debug/examples/drive_stdio [can/shoulder-drive.eds]]

Checks, each printed with its result (exit code 1 on the first failure):
the strings 0x1008..0x100A (segmented upload), the identity (expedited),
writes expedited and segmented (force_segment) read back, the abort codes of
a refused write and of a block upload; the PDOs with the node's object
dictionary from the EDS (can/shoulder-drive.eds): tpdo.read() and
rpdo.read() over SDO, python-canopen's SYNC (no data) answered by the TPDO
that python-canopen decodes through the mapping it read (position and
force equal to the drive's 0x2004/0x2006), an RPDO sent through the
mapping read, a TPDO remapped and saved by python-canopen and its new
frames, reset communication restoring the mapping; NMT start, the SYNC without counter
of network.sync.start() answered by the feedback TPDO with echo 0, an EMCY
seen by python-canopen's EMCY consumer and in the error history 0x1003
(cleared by writing 0), and silence but heartbeat in Stopped.
tests/tests/python_canopen.rs runs it when python3 can import canopen;
docs/can.md gives the last result.
"""

import os
import queue
import subprocess
import sys
import threading
import time

import can
import canopen

NODE = 3


class PipeBus(can.BusABC):
    """A python-can bus whose other end is the drive process."""

    def __init__(self, proc, **kwargs):
        self.proc = proc
        self.rx = queue.Queue()
        self.channel_info = "drive_stdio pipes"
        threading.Thread(target=self._reader, daemon=True).start()
        super().__init__(channel="pipes", **kwargs)

    def _reader(self):
        for line in self.proc.stdout:
            line = line.strip()
            if "#" not in line:
                continue
            ident, data = line.split("#", 1)
            msg = can.Message(
                arbitration_id=int(ident, 16),
                data=bytes.fromhex(data),
                is_extended_id=False,
                timestamp=time.time(),
            )
            self.rx.put(msg)

    def send(self, msg, timeout=None):
        line = "%03X#%s\n" % (msg.arbitration_id, bytes(msg.data).hex().upper())
        self.proc.stdin.write(line)
        self.proc.stdin.flush()

    def _recv_internal(self, timeout):
        try:
            return self.rx.get(timeout=timeout), False
        except queue.Empty:
            return None, False

    def shutdown(self):
        super().shutdown()


def check(name, ok, detail=""):
    print("%-62s %s %s" % (name, "ok" if ok else "FAILED", detail))
    sys.stdout.flush()
    if not ok:
        sys.exit(1)


def start_drive(exe, node_id, od):
    """The drive process, a python-canopen network on its pipes and the
    RemoteNode `node_id` with object dictionary `od`."""
    proc = subprocess.Popen(
        [exe, str(node_id)], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, bufsize=1
    )
    network = canopen.Network(PipeBus(proc))
    network.connect()
    node = canopen.RemoteNode(node_id, od)
    network.add_node(node)
    return proc, network, node


def sync_and_wait(network, pdo, timeout=1.0):
    """Sends a SYNC without data; True when `pdo` was received after it."""
    before = pdo.timestamp
    network.sync.transmit()
    end = time.time() + timeout
    while time.time() < end:
        if pdo.timestamp is not None and pdo.timestamp != before:
            return True
        time.sleep(0.002)
    return False


def pdo_checks(network, node):
    """tpdo.read()/rpdo.read() over SDO, the standard SYNC decoded through
    the mapping read, an RPDO sent through the mapping read, a remapped
    TPDO saved from python-canopen."""
    node.tpdo.read()
    node.rpdo.read()
    tpdo, rpdo = node.tpdo[1], node.rpdo[1]
    layout = [(v.index, v.subindex, v.offset, v.length) for v in tpdo.map]
    check(
        "tpdo.read(): 0x%X, type %d, 4 objects at bits 0/8/28/32" % (tpdo.cob_id, tpdo.trans_type),
        tpdo.cob_id == 0x180 + NODE and tpdo.enabled and tpdo.trans_type == 1
        and layout == [(0x2003, 0, 0, 8), (0x2004, 0, 8, 20), (0x2005, 0, 28, 4), (0x2006, 0, 32, 16)],
        str(layout),
    )
    rlayout = [(v.index, v.offset, v.length) for v in rpdo.map]
    own = [(0x2002 if i == NODE - 1 else 0x0003, 16 * i, 16) for i in range(4)]
    check(
        "rpdo.read(): 0x%X, type 0x%X, own field %d, dummies elsewhere" % (rpdo.cob_id, rpdo.trans_type, NODE),
        rpdo.cob_id == 0x200 and rpdo.enabled and rpdo.trans_type == 0xFF and rlayout == own,
        str(rlayout),
    )
    node.nmt.state = "OPERATIONAL"
    time.sleep(0.05)
    position = int.from_bytes(node.sdo.upload(0x2004, 0), "little")
    force = int.from_bytes(node.sdo.upload(0x2006, 0), "little", signed=True)
    got = sync_and_wait(network, tpdo)  # the CiA 301 SYNC: no data
    check(
        "SYNC (DLC 0) -> TPDO decoded through the mapping read",
        got
        and tpdo["Position"].raw == position == 300000
        and tpdo["Force"].raw == force == 125
        and tpdo["SYNC counter echo"].raw == 0
        and tpdo["Status"].raw == 0x2,
        "position %s um, force %s (0.1 N), status %s, frame %s"
        % (tpdo["Position"].raw, tpdo["Force"].raw, tpdo["Status"].raw, bytes(tpdo.data).hex()),
    )
    rpdo["Force setpoint"].raw = -345
    rpdo.transmit()
    time.sleep(0.05)
    sp = int.from_bytes(node.sdo.upload(0x2002, 0), "little", signed=True)
    check("RPDO sent through the mapping read, 0x2002 = -345", sp == -345, str(sp))
    sync_and_wait(network, tpdo)
    check("status enabled after the setpoint", tpdo["Status"].raw == 0x1, str(tpdo["Status"].raw))
    # Remap from python-canopen: force, position (32 bits), counter; every
    # second SYNC.
    tpdo.clear()
    tpdo.add_variable(0x2006)
    tpdo.add_variable(0x2004)
    tpdo.add_variable(0x2003)
    tpdo.trans_type = 2
    tpdo.enabled = True
    tpdo.save()
    mapped = [int.from_bytes(node.sdo.upload(0x1A00, i), "little") for i in range(0, 4)]
    check(
        "tpdo.save(): 0x1A00 reads back 3 entries",
        mapped == [3, 0x20060010, 0x20040020, 0x20030008],
        str([hex(m) for m in mapped]),
    )
    frames = []

    def record(cob, data, ts):
        frames.append(bytes(data))

    network.subscribe(0x180 + NODE, record)
    for _ in range(4):
        network.sync.transmit()
        time.sleep(0.03)
    check(
        "remapped TPDO: every 2nd SYNC, 7 bytes, decoded by python-canopen",
        len(frames) == 2
        and all(len(f) == 7 for f in frames)
        and tpdo["Force"].raw == 125
        and tpdo["Position"].raw == 300000,
        "%d frames %s" % (len(frames), [f.hex() for f in frames]),
    )
    f = frames[-1] if frames else bytes(7)
    check(
        "remapped TPDO bytes: force LE16, position LE32, counter",
        int.from_bytes(f[0:2], "little", signed=True) == 125
        and int.from_bytes(f[2:6], "little") == 300000
        and f[6] == 0,
        f.hex(),
    )
    network.unsubscribe(0x180 + NODE, record)
    node.nmt.state = "RESET COMMUNICATION"
    time.sleep(0.1)
    node.tpdo.read()
    check("reset communication: today's TPDO mapping again", [v.length for v in tpdo.map] == [8, 20, 4, 16])
    node.nmt.state = "PRE-OPERATIONAL"
    time.sleep(0.05)


def main():
    exe = sys.argv[1] if len(sys.argv) > 1 else "target/debug/examples/drive_stdio"
    eds = sys.argv[2] if len(sys.argv) > 2 else os.path.join(os.path.dirname(os.path.abspath(__file__)), "shoulder-drive.eds")
    proc, network, node = start_drive(exe, NODE, canopen.import_od(eds, NODE))
    seen = []
    for cob in (0x080 + NODE, 0x180 + NODE, 0x580 + NODE, 0x700 + NODE):
        network.subscribe(cob, lambda cob, data, ts: seen.append((cob, bytes(data))))
    time.sleep(0.2)
    try:
        for index, want in (
            (0x1008, b"Hydraulic Shoulder drive"),
            (0x1009, b"simulated 1.0"),
            (0x100A, b"shoulder-canopen "),
        ):
            got = node.sdo.upload(index, 0)
            check("upload 0x%04X (segmented)" % index, got.startswith(want), repr(got))
        vendor = node.sdo.upload(0x1018, 1)
        check("upload 0x1018:01 (expedited)", vendor == (0x0053484C).to_bytes(4, "little"), vendor.hex())
        node.sdo.download(0x2000, 0, (9000).to_bytes(2, "little"))
        check("download 0x2000 expedited, read back", node.sdo.upload(0x2000, 0) == (9000).to_bytes(2, "little"))
        node.sdo.download(0x2000, 0, (11000).to_bytes(2, "little"), force_segment=True)
        check("download 0x2000 segmented, read back", node.sdo.upload(0x2000, 0) == (11000).to_bytes(2, "little"))
        try:
            node.sdo.download(0x1000, 0, (1).to_bytes(4, "little"))
            check("write to const 0x1000 refused", False)
        except canopen.SdoAbortedError as e:
            check("write to const 0x1000 refused 0x06010002", e.code == 0x06010002, hex(e.code))
        try:
            with node.sdo.open(0x1008, 0, "rb", block_transfer=True) as f:
                f.read()
            check("block upload refused", False)
        except canopen.SdoAbortedError as e:
            check("block upload refused 0x05040001", e.code == 0x05040001, hex(e.code))
        check("error history 0x1003:00 empty", node.sdo.upload(0x1003, 0) == b"\x00")
        pdo_checks(network, node)
        node.nmt.state = "OPERATIONAL"
        time.sleep(0.05)
        del seen[:]
        network.sync.start(0.01)  # the CiA 301 SYNC: no data
        time.sleep(0.3)
        network.sync.stop()
        time.sleep(0.05)
        tpdos = [d for c, d in seen if c == 0x180 + NODE]
        check(
            "SYNC without counter answered, echo 0",
            len(tpdos) >= 20 and all(d[0] == 0 for d in tpdos),
            "%d feedback frames" % len(tpdos),
        )
        network.send_message(0x200, b"\x01\x02\x03")  # a malformed setpoint frame
        time.sleep(0.05)
        codes = [e.code for e in node.emcy.log]
        check("EMCY 0x8210 for a malformed setpoint frame", codes == [0x8210], str([hex(c) for c in codes]))
        count = node.sdo.upload(0x1003, 0)[0]
        first = int.from_bytes(node.sdo.upload(0x1003, 1), "little")
        check("error history: 1 entry, 0x8210", count == 1 and first & 0xFFFF == 0x8210, hex(first))
        node.sdo.download(0x1003, 0, b"\x00")
        check("error history cleared by writing 0", node.sdo.upload(0x1003, 0) == b"\x00")
        node.nmt.state = "STOPPED"
        time.sleep(0.05)
        del seen[:]
        network.sync.start(0.01)
        try:
            node.sdo.upload(0x1008, 0)
            answered = True
        except canopen.SdoCommunicationError:
            answered = False
        time.sleep(0.3)
        network.sync.stop()
        others = [(c, d) for c, d in seen if c != 0x700 + NODE]
        beats = [d for c, d in seen if c == 0x700 + NODE]
        check(
            "Stopped: no SDO answer, no PDO, no EMCY; heartbeats 0x04",
            not answered and not others and beats and all(d == b"\x04" for d in beats),
            "%d heartbeats, %d other frames" % (len(beats), len(others)),
        )
    finally:
        network.disconnect()
        proc.stdin.close()
        proc.wait(timeout=5)


if __name__ == "__main__":
    main()
