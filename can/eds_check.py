#!/usr/bin/env python3
"""The drive's EDS (can/shoulder-drive.eds, CiA 306) read by python-canopen's
importer, against a running drive (tests/examples/drive_stdio.rs) read over
SDO by python-canopen: the EDS says what the drive does.

    cargo build -p shoulder-tests --example drive_stdio
    pip install canopen
    python3 can/eds_check.py can/shoulder-drive.eds target/debug/examples/drive_stdio

For nodes 1 and 3: canopen.import_od(EDS, node) must load the file; every
entry it lists must exist on the drive (an SDO upload of it succeeds, with
as many bytes as its DataType has; the sub-index after the last of each
object is refused 0x06090011) and read the EDS default at power-on (with
$NODEID resolved by python-canopen), but for the sensor values (0x2004
position, 0x2006 force: the fixed 0.3 m and 12.5 N of drive_stdio) and
the RPDO mapping entry of the node's own field, which the EDS's [Comments]
state (0x20020010 on node n). Also: [DummyUsage] gives the dummy objects
0x0002..0x0007, the mappable entries are exactly 0x2002..0x2006 and the
profile's control and status words 0x6040, 0x6041, 0x2002 and 0x6040 are
'rww', the hold set-point 0x6394 has unit 0x21 (newton) and prefix -1, a write to a 'ro'/'const' entry is refused 0x06010002 and one to an
'rw' entry with its own default is accepted. Prints each check; exit code
1 on the first failure.
"""

import os
import sys

import canopen
from canopen import objectdictionary as odm

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from python_canopen_check import PipeBus, check, start_drive  # noqa: E402

SIZES = {0x2: 1, 0x3: 2, 0x4: 4, 0x5: 1, 0x6: 2, 0x7: 4}


def entries(od):
    for obj in od.values():
        if isinstance(obj, (odm.ODRecord, odm.ODArray)):
            for sub in obj.values():
                yield obj, sub
        else:
            yield obj, obj


def check_node(eds, exe, node_id):
    od = canopen.import_od(eds, node_id)
    proc, network, node = start_drive(exe, node_id, od)
    try:
        dummies = sorted(i for i in range(1, 8) if i in od)
        check("node %d: [DummyUsage] gives 0x0002..0x0007" % node_id, dummies == [2, 3, 4, 5, 6, 7], str(dummies))
        n = 0
        mappable = set()
        for obj, var in entries(od):
            if var.index < 0x1000:
                continue
            if var.pdo_mappable:
                mappable.add(var.index)
            raw = node.sdo.upload(var.index, var.subindex)
            if var.data_type == odm.VISIBLE_STRING:
                got, want = raw.decode("ascii"), var.default
            else:
                if len(raw) != SIZES[var.data_type]:
                    check("0x%04X:%02X size" % (var.index, var.subindex), False, "%d bytes" % len(raw))
                got = int.from_bytes(raw, "little", signed=var.data_type in (0x2, 0x3, 0x4))
                want = var.default
                if var.index == 0x2004:
                    want = 300000  # 0.3 m in um
                elif var.index == 0x2006:
                    want = 125  # 12.5 N in 0.1 N
                elif var.index == 0x1600 and var.subindex == node_id:
                    want = 0x20020010  # [Comments]: the node's own field
            if got != want:
                check("0x%04X:%02X %s" % (var.index, var.subindex, var.name), False, "drive %r, EDS %r" % (got, want))
            n += 1
            if not var.writable:
                try:
                    node.sdo.download(var.index, var.subindex, raw)
                    check("write to %s 0x%04X:%02X refused" % (var.access_type, var.index, var.subindex), False)
                except canopen.SdoAbortedError as e:
                    if e.code != 0x06010002:
                        check("0x%04X:%02X write abort" % (var.index, var.subindex), False, hex(e.code))
            elif var.index not in (0x1600, 0x1A00, 0x1400, 0x1800):
                node.sdo.download(var.index, var.subindex, raw)
        check("node %d: %d entries read their EDS defaults over SDO" % (node_id, n), n >= 60)
        for obj in od.values():
            if obj.index < 0x1000 or not isinstance(obj, (odm.ODRecord, odm.ODArray)):
                continue
            last = max(obj.subindices)
            try:
                node.sdo.upload(obj.index, last + 1)
                check("0x%04X:%02X refused" % (obj.index, last + 1), False)
            except canopen.SdoAbortedError as e:
                if e.code != 0x06090011:
                    check("0x%04X:%02X abort" % (obj.index, last + 1), False, hex(e.code))
        check("node %d: past the last sub-index of each record: 0x06090011" % node_id, True)
        want_mappable = set(range(0x2002, 0x2007)) | {0x6040, 0x6041}
        check("node %d: PDO-mappable: 0x2002..0x2006, 0x6040, 0x6041" % node_id, mappable == want_mappable, str(sorted(mappable)))
        check("node %d: 0x2002 is rww" % node_id, od[0x2002].access_type == "rww", od[0x2002].access_type)
        check("node %d: 0x6040 is rww" % node_id, od[0x6040].access_type == "rww", od[0x6040].access_type)
        check(
            "node %d: 0x6394 unit newton, prefix deci" % node_id,
            (od[0x6394][2].default, od[0x6394][3].default) == (0x21, -1),
            str((od[0x6394][2].default, od[0x6394][3].default)),
        )
        status = int.from_bytes(node.sdo.upload(0x6041, 0), "little")
        check("node %d: status word ACTIVE (RMHD 1111) at power-on" % node_id, status == 0b1111, hex(status))
        check(
            "node %d: 0x1800:01 $NODEID+0x180 resolved" % node_id,
            od[0x1800][1].default == 0x180 + node_id,
            hex(od[0x1800][1].default),
        )
    finally:
        network.disconnect()
        proc.stdin.close()
        proc.wait(timeout=5)


def main():
    eds = sys.argv[1] if len(sys.argv) > 1 else "can/shoulder-drive.eds"
    exe = sys.argv[2] if len(sys.argv) > 2 else "target/debug/examples/drive_stdio"
    for node_id in (1, 3):
        check_node(eds, exe, node_id)


if __name__ == "__main__":
    main()
