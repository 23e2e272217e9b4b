"""Independent check of `narrated tokenize` against the shards it read (pyarrow only):
which chunk slots exist (every whole `len`-sample slice of every position with any valid
sample in a session) and which must be masked (a sample not valid, or a value of a
present channel group missing). Prints JSON counts and mismatches.

usage: check_tokens.py SHARDS TOKENS LEN
"""
import json
import pathlib
import sys

import pyarrow as pa
import pyarrow.ipc as ipc

GROUPS = ["acc", "free_acc", "gyr"]


def main():
    shards, tokens, n = pathlib.Path(sys.argv[1]), pathlib.Path(sys.argv[2]), int(sys.argv[3])
    index = json.loads((shards / "index.json").read_text())
    imu = pa.concat_tables(
        ipc.open_file(shards / s["tables"]["imu"]["file"]).read_all() for s in index["shards"]
    )
    cols = imu.to_pydict()
    positions = sorted({c.split(".")[0] for c in cols if c.endswith(".valid")})
    expected = {}
    sessions = cols["session"]
    runs, start = [], 0
    for i in range(1, len(sessions) + 1):
        if i == len(sessions) or sessions[i] != sessions[start]:
            runs.append((sessions[start], start, i))
            start = i
    for sid, a, b in runs:
        for p in positions:
            valid = cols[f"{p}.valid"][a:b]
            if not any(valid):
                continue
            present = [g for g in GROUPS if any(v is not None for ax in "xyz" for v in cols[f"{p}.{g}_{ax}"][a:b])]
            for k in range((b - a) // n):
                lo, hi = a + k * n, a + (k + 1) * n
                ok = all(cols[f"{p}.valid"][lo:hi]) and all(
                    v is not None for g in present for ax in "xyz" for v in cols[f"{p}.{g}_{ax}"][lo:hi]
                )
                expected[(sid, p, k)] = (ok, cols["t_ns"][lo])
    t = ipc.open_file(tokens / "tokens.arrow").read_all().to_pydict()
    got = {(s, p, c): (tok is not None, st) for s, p, c, tok, st in zip(t["session"], t["position"], t["chunk"], t["token"], t["start_ns"])}
    mismatch = [list(k) for k in expected if got.get(k) != expected[k]] + [list(k) for k in got if k not in expected]
    print(json.dumps({
        "expected": len(expected),
        "rows": len(got),
        "masked_expected": sum(1 for v in expected.values() if not v[0]),
        "masked": sum(1 for v in got.values() if not v[0]),
        "mismatch": mismatch[:10],
        "tokens_max": max((x for x in t["token"] if x is not None), default=-1),
    }))


main()
