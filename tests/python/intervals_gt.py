"""The expert intervals of an export as `narrated eval detection --gt` JSON lines
(session, start, end in session-clock seconds), read with pyarrow only — an independent
reading of the table the segmenter trains on.

usage: intervals_gt.py SHARDS [SESSION ...]
"""
import json
import pathlib
import sys

import pyarrow as pa
import pyarrow.ipc as ipc


def main():
    shards = pathlib.Path(sys.argv[1])
    keep = set(sys.argv[2:])
    index = json.loads((shards / "index.json").read_text())
    t = pa.concat_tables(
        ipc.open_file(shards / s["tables"]["intervals"]["file"]).read_all()
        for s in index["shards"]
        if "intervals" in s["tables"]
    ).to_pydict()
    for session, start, end in zip(t["session"], t["start_ns"], t["end_ns"]):
        if not keep or session in keep:
            print(json.dumps({"session": session, "start": start / 1e9, "end": end / 1e9}))


main()
