"""Reads an export with pyarrow: every table of every shard listed in index.json, checking
sha256 with hashlib, and prints JSON with row counts, schemas and a few values; polars
reads the same files (its own IPC reader) for the row counts."""
import hashlib
import json
import pathlib
import sys

import polars as pl
import pyarrow as pa
import pyarrow.ipc as ipc


def main():
    root = pathlib.Path(sys.argv[1])
    index = json.loads((root / "index.json").read_text())
    out = {"tables": {}, "sha_ok": True}
    for shard in index["shards"]:
        for name, f in shard["tables"].items():
            data = (root / f["file"]).read_bytes()
            out["sha_ok"] &= hashlib.sha256(data).hexdigest() == f["sha256"]
            table = ipc.open_file(pa.BufferReader(data)).read_all()
            t = out["tables"].setdefault(name, {"rows": 0, "columns": table.column_names, "meta": {k.decode(): v.decode() for k, v in (table.schema.metadata or {}).items()}, "sessions": []})
            t["rows"] += table.num_rows
            if "session" in table.column_names:
                t["sessions"] += sorted(set(table.column("session").to_pylist()))
            if name == "intervals":
                t["class_id"] = t.get("class_id", []) + table.column("class_id").to_pylist()
                t["class_key"] = t.get("class_key", []) + table.column("class_key").to_pylist()
            if name == "imu":
                t["wrist_r_valid_true"] = t.get("wrist_r_valid_true", 0) + sum(table.column("wrist_r.valid").to_pylist())
                t["head_acc_x_nulls"] = t.get("head_acc_x_nulls", 0) + table.column("head.acc_x").null_count
    out["polars_rows"] = {}
    for shard in index["shards"]:
        for name, f in shard["tables"].items():
            rows = pl.read_ipc(root / f["file"]).height
            out["polars_rows"][name] = out["polars_rows"].get(name, 0) + rows
    json.dump(out, sys.stdout)


if __name__ == "__main__":
    main()
