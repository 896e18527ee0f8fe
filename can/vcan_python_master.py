#!/usr/bin/env python3
"""python-canopen (a CiA 301 master nobody here wrote) as the master of the
simulated shoulder, `host --iface IFACE sim`, over real SocketCAN.

    python3 can/vcan_python_master.py IFACE [--eds FILE]

Run by tests/tests/vcan_python.rs inside the test VM (docs/vcan-vm.md,
"Python in the VM"); prints one JSON object with what it read and counted,
which the Rust test compares with the object dictionary (canopen/src/od.rs).
The checks that need no project truth are made here; a failed one prints
{"failed": ...} and exits 1.

- NMT: each drive to Operational, Stopped, Pre-operational, confirmed by
  its heartbeat as python-canopen's NmtMaster sees it; a Stopped drive
  answers no SDO (python-canopen times out).
- SDO: expedited uploads of 0x1000 and 0x1018:01..04, segmented uploads of
  the strings 0x1008/0x1009/0x100A, a download forced segmented
  (force_segment) read back.
- The standard SYNC of network.sync.start() (no data, CiA 301's default):
  no TPDO before it, TPDOs of all four drives while it runs, none after
  network.sync.stop().
- With --eds (the drives' EDS, once the object dictionary has the PDO
  objects): tpdo.read() reads the mapping through SDO, and the TPDOs that
  the standard SYNC produces are decoded through it.
"""

import json
import sys
import threading
import time

import canopen

DRIVES = (1, 2, 3, 4)


def fail(what, **detail):
    print(json.dumps({"failed": what, **detail}), flush=True)
    sys.exit(1)


def u32(b):
    return int.from_bytes(b, "little")


def main():
    iface = sys.argv[1]
    eds = sys.argv[sys.argv.index("--eds") + 1] if "--eds" in sys.argv else None
    net = canopen.Network()
    net.connect(interface="socketcan", channel=iface)
    out = {"drives": {}}
    try:
        nodes = {}
        for n in DRIVES:
            node = canopen.RemoteNode(n, eds if eds else canopen.ObjectDictionary())
            net.add_node(node)
            node.sdo.RESPONSE_TIMEOUT = 1.0
            nodes[n] = node

        # NMT, per node, confirmed by the heartbeat.
        for n, node in nodes.items():
            seq = []
            for state in ("OPERATIONAL", "STOPPED", "PRE-OPERATIONAL"):
                node.nmt.state = state
                deadline = time.time() + 3
                while time.time() < deadline:
                    node.nmt.wait_for_heartbeat(timeout=1)
                    if node.nmt.state == state:
                        break
                seq.append(node.nmt.state)
                if state == "STOPPED":
                    t0 = time.time()
                    try:
                        node.sdo.upload(0x1000, 0)
                        fail("a Stopped drive answered an SDO", node=n)
                    except canopen.SdoCommunicationError:
                        pass
                    out.setdefault("stopped_sdo_timeout_s", round(time.time() - t0, 3))
            out["drives"][str(n)] = {"nmt": seq}

        # SDO: expedited and segmented uploads, timed.
        for n, node in nodes.items():
            d = out["drives"][str(n)]
            t0 = time.time()
            d["device_type"] = u32(node.sdo.upload(0x1000, 0))
            d["expedited_s"] = time.time() - t0
            d["identity"] = [u32(node.sdo.upload(0x1018, s)) for s in (1, 2, 3, 4)]
            t0 = time.time()
            d["device_name"] = node.sdo.upload(0x1008, 0).decode("ascii")
            d["segmented_s"] = time.time() - t0
            d["hardware_version"] = node.sdo.upload(0x1009, 0).decode("ascii")
            d["software_version"] = node.sdo.upload(0x100A, 0).decode("ascii")
        # A download forced segmented (0x2000, force limit, u16), read back,
        # and the default written back the same way.
        node = nodes[2]
        old = node.sdo.upload(0x2000, 0)
        node.sdo.download(0x2000, 0, (9000).to_bytes(2, "little"), force_segment=True)
        out["segmented_download_read_back"] = u32(node.sdo.upload(0x2000, 0))
        node.sdo.download(0x2000, 0, old, force_segment=True)

        # The standard SYNC (no data) and the drives' TPDOs.
        counts = {n: 0 for n in DRIVES}
        frames = {n: [] for n in DRIVES}
        lock = threading.Lock()

        def on_tpdo(can_id, data, timestamp):
            with lock:
                counts[can_id - 0x180] += 1
                if len(frames[can_id - 0x180]) < 3:
                    frames[can_id - 0x180].append(bytes(data).hex())

        for n in DRIVES:
            net.subscribe(0x180 + n, on_tpdo)
        net.nmt.state = "OPERATIONAL"  # NMT start, all nodes
        for node in nodes.values():
            node.nmt.wait_for_heartbeat(timeout=2)
        time.sleep(0.5)
        with lock:
            out["tpdo_before_sync"] = sum(counts.values())
        period = 0.02
        mapped = {}
        if eds:
            # The mapping, read from the drives through SDO.
            for n, node in nodes.items():
                node.tpdo.read()
                node.tpdo.subscribe()
                maps = [m for m in node.tpdo.values() if m.enabled]
                mapped[str(n)] = [
                    {"cob_id": m.cob_id, "trans_type": m.trans_type,
                     "vars": [(v.index, v.subindex, v.length) for v in m.map]}
                    for m in maps
                ]
        with lock:
            for n in DRIVES:
                counts[n] = 0
        t0 = time.time()
        net.sync.start(period)
        time.sleep(2.0)
        net.sync.stop()
        sync_s = time.time() - t0
        time.sleep(0.3)
        with lock:
            out["tpdo_during_sync"] = dict((str(k), v) for k, v in counts.items())
            out["tpdo_frames"] = dict((str(k), v) for k, v in frames.items())
            for n in DRIVES:
                counts[n] = 0
        time.sleep(0.5)
        with lock:
            out["tpdo_after_sync"] = sum(counts.values())
        out["sync_period_s"] = period
        out["sync_seconds"] = sync_s
        if eds:
            out["tpdo_mapping"] = mapped
            # Decoded through the mapping python-canopen read.
            decoded = {}
            for n, node in nodes.items():
                m = next(m for m in node.tpdo.values() if m.enabled)
                net.sync.transmit()
                m.wait_for_reception(timeout=1)
                decoded[str(n)] = {v.name: v.raw for v in m.map}
            out["tpdo_decoded"] = decoded
        net.nmt.state = "PRE-OPERATIONAL"
        if out["tpdo_before_sync"] != 0:
            fail("TPDOs without SYNC", count=out["tpdo_before_sync"])
        if out["tpdo_after_sync"] != 0:
            fail("TPDOs after the SYNC stopped", count=out["tpdo_after_sync"])
        if min(out["tpdo_during_sync"].values()) == 0:
            fail("a drive sent no TPDO on the standard SYNC", counts=out["tpdo_during_sync"])
    finally:
        net.disconnect()
    print(json.dumps(out), flush=True)


if __name__ == "__main__":
    main()
