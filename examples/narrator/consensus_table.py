#!/usr/bin/env python3
"""The consensus captioner against the nearest training caption, paired by token folder.

Usage: consensus_table.py DIR

DIR holds `narrated eval tokens --consensus 1,4,8 --json` outputs, one per token folder
(`cons-tokens-<fold>-s<seed>-e<epochs>.json`, as in
docs/results/narrator/token-evidence/consensus/). For each part and k it prints the mean ±
sample std over the files of (consensus at k) − (consensus at 1, which is the nearest
caption) for Macro-F1 over the classes present, accuracy and BERTScore-F1, and in how many
files the consensus is ahead.
"""
import glob
import json
import statistics
import sys


def main(folder):
    rows = {}
    files = sorted(glob.glob(f"{folder}/cons-tokens-*.json"))
    if not files:
        sys.exit(f"{folder}: no cons-tokens-*.json")
    for path in files:
        report = json.load(open(path))
        for part in ("validation", "test"):
            for c in report[part]["consensus"]:
                s = c["scores"]
                figures = (s["closed_set"]["macro_f1_present"], s["closed_set"]["accuracy"], s["bertscore_f1"])
                rows.setdefault((part, c["k"]), []).append(figures)
    print("| part | k | Macro-F1 (present) | accuracy | BERTScore-F1 | ahead on Macro-F1 |")
    print("|---|---:|---:|---:|---:|---:|")
    for (part, k), figures in sorted(rows.items()):
        if k == 1:
            continue
        base = rows[(part, 1)]
        diffs = [[a - b for a, b in zip(f, g)] for f, g in zip(figures, base)]
        cells = []
        for i in range(3):
            xs = [d[i] for d in diffs]
            sd = statistics.stdev(xs) if len(xs) > 1 else 0.0
            cells.append(f"{statistics.mean(xs):+.3f} ± {sd:.3f}")
        ahead = sum(d[0] > 0 for d in diffs)
        print(f"| {part} | {k} | {' | '.join(cells)} | {ahead} of {len(diffs)} |")


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    main(sys.argv[1])
