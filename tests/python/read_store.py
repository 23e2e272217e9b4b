"""Reads every Arrow IPC table of a session directory with pyarrow (an independent
reader) and prints, as JSON: per table its schema metadata, fields (type, nullability,
field metadata) and all values (nulls as null, NaN as the string "NaN")."""
import json
import math
import pathlib
import sys

import pyarrow as pa
import pyarrow.ipc as ipc


def clean(v):
    if isinstance(v, float) and math.isnan(v):
        return "NaN"
    if isinstance(v, list):
        return [clean(x) for x in v]
    if isinstance(v, dict):
        return {k: clean(x) for k, x in v.items()}
    return v


def main():
    root = pathlib.Path(sys.argv[1])
    out = {}
    for path in sorted(root.rglob("*.arrow")):
        with pa.memory_map(str(path)) as source:
            table = ipc.open_file(source).read_all()
        out[str(path.relative_to(root))] = {
            "metadata": {k.decode(): v.decode() for k, v in (table.schema.metadata or {}).items()},
            "fields": [
                {
                    "name": f.name,
                    "type": str(f.type),
                    "nullable": f.nullable,
                    "metadata": {k.decode(): v.decode() for k, v in (f.metadata or {}).items()},
                }
                for f in table.schema
            ],
            "rows": table.num_rows,
            "columns": {name: clean(table.column(name).to_pylist()) for name in table.column_names},
        }
    json.dump(out, sys.stdout)


if __name__ == "__main__":
    main()
