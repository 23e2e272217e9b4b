"""Does the handedness gate's measure find the left-handed? Per session of an export, the
arm activity `--recall-hand` reads (`model/src/narrator/hand.rs`: the mean |ω|² over
valid samples with all three gyroscope axes, summed over the arm positions observed on
both sides, left against right), beside the simulator's `right_handed` from each raw
session's `truth.json`.

Usage: python3 examples/narrator/arm_activity.py SHARDS RAW_DIR [--summary]
Prints `session hand ln(left/right) gate` per session, then the confusion counts.
"""
import json
import math
import pathlib
import sys

import numpy as np
import pyarrow.ipc as ipc

ARMS = [("upper_arm_l", "upper_arm_r"), ("forearm_l", "forearm_r"), ("wrist_l", "wrist_r")]


def rotation(table, names, rows, position):
    if f"{position}.valid" not in names:
        return None
    valid = table.column(f"{position}.valid").to_numpy(zero_copy_only=False)[rows]
    axes = []
    for a in "xyz":
        name = f"{position}.gyr_{a}"
        if name not in names:
            return None
        col = table.column(name)
        values = col.to_numpy(zero_copy_only=False).astype(np.float64)[rows]
        ok = ~np.asarray(col.is_null().to_numpy(zero_copy_only=False))[rows]
        axes.append((values, ok))
    keep = valid.copy()
    for values, ok in axes:
        keep &= ok
    w2 = sum(np.where(keep, values, 0.0) ** 2 for values, _ in axes)
    keep &= np.isfinite(w2)
    return float(w2[keep].mean()) if keep.any() else None


def activity(shards):
    out = {}
    for shard in sorted(pathlib.Path(shards).glob("shard-*/imu.arrow")):
        table = ipc.open_file(shard).read_all()
        names = set(table.column_names)
        session = np.array(table.column("session").to_pylist())
        for s in dict.fromkeys(session):
            rows = session == s
            left = right = 0.0
            pairs = 0
            for l, r in ARMS:
                a, b = rotation(table, names, rows, l), rotation(table, names, rows, r)
                if a is None or b is None:
                    continue
                left, right, pairs = left + a, right + b, pairs + 1
            if pairs:
                out[s] = (left, right)
    return out


def right_handed(raw):
    out = {}
    for truth in sorted(pathlib.Path(raw).glob("*/truth.json")):
        text = json.load(open(truth))
        stack = [text]
        while stack:
            o = stack.pop()
            if isinstance(o, dict):
                if "right_handed" in o:
                    out[truth.parent.name] = o["right_handed"]
                    break
                stack.extend(o.values())
            elif isinstance(o, list):
                stack.extend(o)
    return out


def main():
    hands = right_handed(sys.argv[2])
    counts = {}
    for s, (left, right) in sorted(activity(sys.argv[1]).items()):
        hand = {True: "right", False: "left", None: "?"}[hands.get(s)]
        gate = "left" if left > right else "right"
        counts[(hand, gate)] = counts.get((hand, gate), 0) + 1
        if "--summary" not in sys.argv:
            print(f"{s} {hand:5} {math.log(left / right):+.3f} {gate}")
    for (hand, gate), n in sorted(counts.items()):
        print(f"hand {hand:5} gate {gate:5} {n}")


if __name__ == "__main__":
    main()
