"""Does handedness decide the memory's search? Leave-one-participant-out 1-NN over a
narrator run's memory (`RUN/memory.json`), plain and mirror-invariant (the query's left
and right positions swapped, the better similarity kept: `--recall-mirror`), split by
the participant's handedness (the simulator's `right_handed`, read from each raw
session's `truth.json`) and by manipulation classes against the rest. The similarity is
the memory's Hellinger kernel with its length term (`model/src/narrator/memory.rs`).

Also the gate per participant that the notes try: mirror all of a participant's events
when their best swapped matches are on average closer than their best plain ones.

Usage: python3 examples/narrator/handedness.py RUN/memory.json RAW_DIR
Prints each participant's gate, then per group the entries and the 1-NN class accuracy:
plain, mirror-invariant per event, gated per participant.
"""
import collections
import json
import math
import pathlib
import sys

# BodyPosition::ALL indices: upper_arm, forearm, wrist, thigh, shin, foot, left then right.
SWAP = {3: 4, 4: 3, 5: 6, 6: 5, 7: 8, 8: 7, 9: 10, 10: 9, 11: 12, 12: 11, 13: 14, 14: 13}
MANIPULATION = {"drink", "eat", "pick", "place", "pour", "reach"}


def right_handed(raw):
    def find(o):
        if isinstance(o, dict):
            for k, v in o.items():
                if k == "right_handed":
                    return v
                r = find(v)
                if r is not None:
                    return r
        return None

    out = {}
    for truth in sorted(pathlib.Path(raw).glob("*/truth.json")):
        participant = truth.parent.name.split("_")[0]
        out[participant] = find(json.load(open(truth)))
    return out


def histograms(tokens, mirror):
    out = {}
    for p in tokens:
        body = SWAP.get(p["body"], p["body"]) if mirror else p["body"]
        total = sum(c for _, c in p["counts"])
        out[body] = {code: math.sqrt(c / total) for code, c in p["counts"]}
    return out


def similarity(q, e, lq, le, weight):
    shared = sum(
        sum(v * e[b].get(c, 0.0) for c, v in hq.items()) for b, hq in q.items() if b in e
    )
    return shared / max(len(q), 1) - weight * abs(lq - le)


def main():
    memory = json.load(open(sys.argv[1]))
    hands = right_handed(sys.argv[2])
    entries, weight = memory["entries"], memory["length_weight"]
    plain = [histograms(e["tokens"], False) for e in entries]
    swapped = [histograms(e["tokens"], True) for e in entries]
    length = [math.log(max(e["end_s"] - e["start_s"], 1e-3)) for e in entries]
    # Per entry, the best other participant's entry: plain, swapped, and the better of both.
    best = []
    for i, e in enumerate(entries):
        b = [(-9.0, None)] * 3
        for j, f in enumerate(entries):
            if f["participant"] == e["participant"]:
                continue
            s = similarity(plain[i], plain[j], length[i], length[j], weight)
            m = similarity(swapped[i], plain[j], length[i], length[j], weight)
            for k, v in enumerate((s, m, max(s, m))):
                if v > b[k][0]:
                    b[k] = (v, j)
        best.append(b)
    # The gate per participant: mirror all of its events when their best swapped matches
    # are closer on average than their best plain ones.
    by = collections.defaultdict(list)
    for i, e in enumerate(entries):
        by[e["participant"]].append(i)
    gate = {}
    for p, ids in sorted(by.items()):
        mean_plain = sum(best[i][0][0] for i in ids) / len(ids)
        mean_swapped = sum(best[i][1][0] for i in ids) / len(ids)
        gate[p] = mean_swapped > mean_plain
        hand = "right" if hands.get(p, True) else "LEFT"
        print(f"{p} {hand:5} mean best match plain {mean_plain:.4f}, swapped {mean_swapped:.4f}"
              f" -> {'mirror' if gate[p] else 'plain'}")
    groups = collections.defaultdict(lambda: [0, 0, 0, 0])
    for i, e in enumerate(entries):
        hand = "right-handed" if hands.get(e["participant"], True) else "left-handed"
        kind = "manipulation" if e["class"] in MANIPULATION else "other classes"
        gated = best[i][1] if gate[e["participant"]] else best[i][0]
        g = groups[(hand, kind)]
        g[0] += 1
        for k, (_, j) in enumerate((best[i][0], best[i][2], gated)):
            g[k + 1] += entries[j]["class"] == e["class"]
    print("1-NN class accuracy: plain, mirror-invariant per event (--recall-mirror), gated per participant")
    for (hand, kind), (n, a, b, c) in sorted(groups.items()):
        print(f"{hand:13} {kind:14} {n:4}  {a / n:.3f}  {b / n:.3f}  {c / n:.3f}")


if __name__ == "__main__":
    main()
