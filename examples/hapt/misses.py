#!/usr/bin/env python3
"""Why stage 2 misses the expert intervals it misses: each test interval of each fold,
classed by what the fold's timeline has where it lies.

Usage: misses.py GT_DIR PRED_DIR:FOLD [PRED_DIR:FOLD ...] > misses.md

GT_DIR holds `narrated annotations export --format jsonl` files, one per session
(`<session>.jsonl`); each PRED_DIR is a `narrated segment` output of one fold's run on
that fold's test sessions (`<session>.jsonl`; the sessions of FOLD, a participant id, are
the ones whose name starts with it). Only the standard library is needed.

An interval is *found* when an output interval overlaps it at tIoU >= 0.5, as the
benchmark's Recall@0.5 counts it. A miss is put in the first class that fits, by its best
overlapping output interval:
  - nothing near: no output interval reaches tIoU 0.1;
  - inside a longer one: an output covers >= 80 % of it but is too long, i.e. it was
    merged with its neighbours; "fused" when that output is several windows' fragments
    joined by fragment fusion (its `fragments` > 1), "one window" otherwise;
  - cut at a window edge: the output covers part of it and one of its ends lies on the
    10 s inference stride (a fragment fusion did not join);
  - partly covered: any other partial overlap.
"""

import json
import sys
from collections import Counter, defaultdict
from pathlib import Path

STRIDE_S = 10.0
KINDS = [
    "found",
    "nothing near",
    "inside a longer one (fused)",
    "inside a longer one (one window)",
    "cut at a window edge",
    "partly covered",
]


def tiou(a, b):
    inter = max(0.0, min(a[1], b[1]) - max(a[0], b[0]))
    union = max(a[1], b[1]) - min(a[0], b[0])
    return inter / union if union > 0 else 0.0


def read_lines(path):
    out = []
    with open(path, encoding="utf-8") as f:
        for no, line in enumerate(f, 1):
            if not line.strip():
                continue
            try:
                out.append(json.loads(line))
            except json.JSONDecodeError as e:
                sys.exit(f"{path}:{no}: not JSON ({e})")
    return out


def kind(truth, pred):
    if not pred:
        return "nothing near"
    best = max(pred, key=lambda p: tiou(truth, (p["start"], p["end"])))
    span = (best["start"], best["end"])
    t = tiou(truth, span)
    if t >= 0.5:
        return "found"
    if t < 0.1:
        return "nothing near"
    inter = max(0.0, min(truth[1], span[1]) - max(truth[0], span[0]))
    if inter / (truth[1] - truth[0]) >= 0.8:
        fused = best.get("fragments", 1) > 1
        return "inside a longer one (fused)" if fused else "inside a longer one (one window)"
    on_edge = any(abs(x / STRIDE_S - round(x / STRIDE_S)) * STRIDE_S < 0.05 for x in span)
    return "cut at a window edge" if on_edge else "partly covered"


def main(argv):
    if len(argv) < 3:
        sys.exit(__doc__)
    gt_dir = Path(argv[1])
    counts = defaultdict(Counter)
    for arg in argv[2:]:
        pred_dir, _, fold = arg.rpartition(":")
        if not pred_dir or not fold:
            sys.exit(f"{arg}: expected PRED_DIR:FOLD")
        sessions = sorted(p for p in Path(pred_dir).glob(f"{fold}*.jsonl"))
        if not sessions:
            sys.exit(f"{pred_dir}: no {fold}*.jsonl timeline")
        for path in sessions:
            gt_path = gt_dir / path.name
            if not gt_path.exists():
                sys.exit(f"{gt_path}: no expert intervals for {path}")
            pred = read_lines(path)
            for g in read_lines(gt_path):
                iv = g["interval"]
                truth = (iv["start"] / 1e9, iv["end"] / 1e9)
                counts[g.get("class_key") or "(none)"][kind(truth, pred)] += 1
    print("| Class | n | " + " | ".join(KINDS) + " |")
    print("|---|---:|" + "---:|" * len(KINDS))
    for cls in sorted(counts):
        c = counts[cls]
        print(f"| {cls} | {sum(c.values())} | " + " | ".join(str(c[k]) for k in KINDS) + " |")


if __name__ == "__main__":
    main(sys.argv)
