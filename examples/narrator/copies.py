#!/usr/bin/env python3
"""How often a narrator run's test captions are its nearest training caption, word for word.

Per test event of RUN/captions.jsonl: the nearest training caption, ranked as
`narrator::memory` ranks the memory's entries (the mean Bhattacharyya coefficient of the
square-rooted code histograms over the event's positions, less 0.1 * |difference of log
lengths|, the first entry on ties), beside the model's caption. Prints how many captions
copy it, and of the others ("departures") how many equal one of the event's references,
against how many the nearest caption would have got right there. With a memory that keeps
every narration (`paraphrases`, written since `--recall-narrations` exists) it also counts
the captions that are any narration of the nearest entry (`copy_any`): what a copy is when
the prompt said all of them.

Reports written since the `departures` field exist say the same at the class level for
validation and test; this script serves the runs collected before it (whose folders keep
captions.jsonl but not memory.json: pass the memory of any run of the same fold and tokens,
which is the same file). Needs pyarrow.

Usage: copies.py RUN TOKENS_DIR [MEMORY_JSON]"""
import json, math, sys, collections
import pyarrow.ipc as ipc
ALL = ["head","chest","pelvis","upper_arm_l","upper_arm_r","forearm_l","forearm_r","wrist_l",
       "wrist_r","thigh_l","thigh_r","shin_l","shin_r","foot_l","foot_r"]
run, tokdir = sys.argv[1], sys.argv[2]
mem = json.load(open(sys.argv[3] if len(sys.argv) > 3 else f"{run}/memory.json"))
C, chunk_s, maxc, w = mem["codebook"], mem["chunk_s"], mem["max_chunks"], mem["length_weight"]
t = ipc.open_file(f"{tokdir}/tokens.arrow").read_all().to_pydict()
tracks = collections.defaultdict(dict)
for s, p, c, tok in zip(t["session"], t["position"], t["chunk"], t["token"]):
    tracks[s].setdefault(p, {})[c] = tok
def chunks(a, b):
    first = max(math.ceil(a / chunk_s - 0.5), 0); last = max(math.floor(b / chunk_s - 0.5) + 1, 0)
    if last <= first:
        mid = max(math.floor((a + b) * 0.5 / chunk_s), 0); first, last = mid, mid + 1
    n = last - first
    if n > maxc:
        skip = (n - maxc) // 2; first, last = first + skip, first + skip + maxc
    return first, last
def key(poscounts, a, b):
    out = {}
    for body, counts in poscounts:
        tot = sum(n for _, n in counts)
        out[body] = {code: math.sqrt(n / max(tot, 1)) for code, n in counts}
    return out, math.log(max(b - a, 1e-3))
def query(session, a, b):
    f, l = chunks(a, b); pcs = []
    for p in sorted(tracks[session], key=ALL.index):
        cnt = collections.Counter(tracks[session][p].get(k, C) if tracks[session][p].get(k) is not None else C for k in range(f, l))
        pcs.append((ALL.index(p), sorted(cnt.items())))
    return key(pcs, a, b)
keys = [key([(p["body"], p["counts"]) for p in e["tokens"]], e["start_s"], e["end_s"]) for e in mem["entries"]]
def nearest(session, a, b):
    (q, ql) = query(session, a, b); n = max(len(q), 1); best = None
    for i, (m, ml) in enumerate(keys):
        s = sum(sum(v * m[body].get(code, 0.0) for code, v in hist.items()) for body, hist in q.items() if body in m) / n
        s -= w * abs(ql - ml)
        if best is None or s > best[0]: best = (s, i)
    return mem["entries"][best[1]]
rows = [json.loads(l) for l in open(f"{run}/captions.jsonl")]
stats = collections.Counter()
for r in rows:
    entry = nearest(r["session"], r["start"], r["end"])
    nn = entry["caption"]
    refs = set(r["references"]); cap = r["caption"]
    copy = cap == nn
    stats["events"] += 1; stats["copy"] += copy
    stats["copy_any"] += cap == nn or cap in entry.get("paraphrases", [])
    stats["model_hit"] += cap in refs; stats["nn_hit"] += nn in refs
    if not copy:
        stats["departures"] += 1
        stats["departure_hit"] += cap in refs; stats["departure_nn_hit"] += nn in refs
print(run.split('/')[-1], dict(stats))
