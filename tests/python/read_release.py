"""Reads every Parquet file of a release with pyarrow and prints row counts per config."""
import json
import pathlib
import sys

import pyarrow.parquet as pq

root = pathlib.Path(sys.argv[1])
out = {}
for p in sorted(root.glob("data/*/*.parquet")):
    t = pq.read_table(p)
    out[p.parent.name] = {"rows": t.num_rows, "columns": t.column_names}
    if p.parent.name == "sessions":
        out["sessions"]["participant"] = t.column("participant").to_pylist()
json.dump(out, sys.stdout)
