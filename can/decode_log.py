#!/usr/bin/env python3
"""Decode a candump -L log with can/shoulder.dbc through cantools (pip
install cantools), independently of the Rust codec, and check it.

    python3 can/decode_log.py [--dbc can/shoulder.dbc] [--print] LOG

Checks: every frame is a message of the DBC with its length and every
signal inside its [min|max] range; the SYNC counter runs 1..240 without gaps;
every feedback frame echoes the counter of the last SYNC. Prints a summary
(frames, seconds, frames per message) and exits 1 on any violation.
"""
import argparse
import re
import sys
from collections import Counter

import cantools

LINE = re.compile(r"^\((\d+(?:\.\d+)?)\)\s+(\S+)\s+([0-9A-Fa-f]{3}|[0-9A-Fa-f]{8})#([0-9A-Fa-f]*|R\d?)$")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--dbc", default="can/shoulder.dbc")
    ap.add_argument("--print", action="store_true", help="print every decoded frame")
    ap.add_argument("log")
    a = ap.parse_args()
    db = cantools.database.load_file(a.dbc, strict=True)
    problems = []
    per = Counter()
    last_sync = None
    first = last = None
    n = 0
    with open(a.log) as f:
        for lineno, line in enumerate(f, 1):
            line = line.strip()
            if not line:
                continue
            m = LINE.match(line)
            if not m:
                problems.append(f"line {lineno}: not a candump -L line: {line!r}")
                continue
            t = float(m.group(1))
            first = t if first is None else first
            last = t
            can_id = int(m.group(3), 16)
            data = m.group(4)
            n += 1
            if data.startswith("R"):
                problems.append(f"line {lineno}: remote frame 0x{can_id:03X}")
                continue
            payload = bytes.fromhex(data)
            try:
                msg = db.get_message_by_frame_id(can_id)
            except KeyError:
                problems.append(f"line {lineno}: unknown id 0x{can_id:03X}")
                continue
            if len(payload) != msg.length:
                problems.append(f"line {lineno}: {msg.name} has {len(payload)} bytes, expected {msg.length}")
                continue
            values = msg.decode(payload, decode_choices=False, scaling=True)
            for s in msg.signals:
                v = values[s.name]
                lo, hi = s.minimum, s.maximum
                if (lo is not None and v < lo - 1e-9) or (hi is not None and v > hi + 1e-9):
                    problems.append(f"line {lineno}: {s.name} = {v} outside [{lo}, {hi}]")
            per[msg.name] += 1
            if msg.name == "SYNC":
                c = values["SYNC_Counter"]
                if last_sync is not None and c != (1 if last_sync >= 240 else last_sync + 1):
                    problems.append(f"line {lineno}: SYNC counter {c} after {last_sync}")
                last_sync = c
            elif msg.name.startswith("Feedback_"):
                node = msg.name.split("_")[1]
                c = values[f"Counter{node}"]
                if c != last_sync:
                    problems.append(f"line {lineno}: feedback of node {node} echoes {c}, last SYNC {last_sync}")
            if a.print:
                print(f"{t:.6f} {msg.name} {values}")
    secs = (last - first) if n else 0.0
    print(f"{n} frames in {secs:.3f} s; " + ", ".join(f"{k} {v}" for k, v in sorted(per.items())))
    for p in problems[:20]:
        print(p)
    if problems:
        print(f"{len(problems)} problem(s)")
        return 1
    print("ok: every frame known, in range, counters continuous")
    return 0


if __name__ == "__main__":
    sys.exit(main())
