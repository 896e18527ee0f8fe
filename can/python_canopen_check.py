#!/usr/bin/env python3
"""python-canopen, a CiA 301 master written by others, against one simulated
drive (tests/examples/drive_stdio.rs) over a python-can bus on pipes.

    cargo build -p shoulder-tests --example drive_stdio
    pip install canopen            # python-canopen and python-can
    python3 can/python_canopen_check.py [target/debug/examples/drive_stdio]

Checks, each printed with its result (exit code 1 on the first failure):
the strings 0x1008..0x100A (segmented upload), the identity (expedited),
writes expedited and segmented (force_segment) read back, the abort codes of
a refused write and of a block upload, NMT start, the SYNC without counter
of network.sync.start() answered by the feedback TPDO with echo 0, an EMCY
seen by python-canopen's EMCY consumer and in the error history 0x1003
(cleared by writing 0), and silence but heartbeat in Stopped. Not run by CI
(python-canopen is not a dependency of the project): docs/can.md gives the
last result.
"""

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
    if not ok:
        sys.exit(1)


def main():
    exe = sys.argv[1] if len(sys.argv) > 1 else "target/debug/examples/drive_stdio"
    proc = subprocess.Popen(
        [exe, str(NODE)], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, bufsize=1
    )
    bus = PipeBus(proc)
    network = canopen.Network(bus)
    network.connect()
    node = canopen.RemoteNode(NODE, canopen.ObjectDictionary())
    network.add_node(node)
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
