"""Reads a release with independent tools and prints what they see, as JSON.

pyarrow: every Parquet file's rows and columns; DuckDB: the IMU rows per session by glob;
Hugging Face `datasets`: every config of the card loaded with `load_dataset` (splits, rows);
mlcroissant: validation of croissant.json and records of two record sets; the candidate
pools of splits/xs.json recomputed from the intervals with our own normalization.
"""
import json
import pathlib
import re
import sys
import warnings

import duckdb
import pyarrow.parquet as pq

root = pathlib.Path(sys.argv[1])
out = {"tables": {}}
for p in sorted(root.glob("data/*/*.parquet")):
    t = pq.read_table(p)
    out["tables"][p.parent.name] = {"rows": t.num_rows, "columns": t.column_names}
sessions = pq.read_table(root / "data/sessions/train-00000-of-00001.parquet")
out["participants"] = sessions.column("participant").to_pylist()

con = duckdb.connect()
out["duckdb_imu_rows"] = dict(
    con.execute(
        f"SELECT session, count(*) FROM read_parquet('{root}/data/imu/*.parquet') "
        "GROUP BY session ORDER BY session"
    ).fetchall()
)

warnings.simplefilter("ignore")
import os  # noqa: E402

os.environ.setdefault("HF_DATASETS_OFFLINE", "1")
os.environ.setdefault("HF_HUB_OFFLINE", "1")
import datasets  # noqa: E402

datasets.disable_progress_bars()
out["hf"] = {}
for config in datasets.get_dataset_config_names(str(root)):
    try:
        d = datasets.load_dataset(str(root), config, cache_dir=str(root.parent / ".hf-cache"))
    except ValueError as e:
        raise SystemExit(f"load_dataset({root}, {config}): {e}")
    out["hf"][config] = {split: d[split].num_rows for split in d}
import mlcroissant as mlc  # noqa: E402  (slow import, after the fast checks)

ds = mlc.Dataset(jsonld=str(root / "croissant.json"))
out["croissant_record_sets"] = sorted(r.name for r in ds.metadata.record_sets)
out["croissant_issues"] = [str(e) for e in ds.metadata.ctx.issues.errors]
out["croissant_warnings"] = [str(e) for e in ds.metadata.ctx.issues.warnings]
out["croissant_taxonomy"] = [
    (r["taxonomy/key"].decode(), r["taxonomy/instances"]) for r in ds.records("taxonomy")
]
out["croissant_sessions"] = sorted(r["sessions/session"].decode() for r in ds.records("sessions"))


def normalize(s):
    s = "".join(c for c in s.lower() if c.isalnum() or c.isspace())
    return " ".join(s.split())


intervals = pq.read_table(root / "data/intervals/train-00000-of-00001.parquet").to_pylist()
xs = json.loads((root / "splits/xs.json").read_text())
out["pools_match"] = all(
    f["candidate_pool"]
    == sorted(
        {
            normalize(n["text"])
            for iv in intervals
            if iv["session"] in f["test"]["sessions"]
            for n in iv["narrations"]
            if n["source"] == "expert" and normalize(n["text"])
        }
    )
    for f in xs["folds"]
)
out["pool_sizes"] = [len(f["candidate_pool"]) for f in xs["folds"]]
json.dump(out, sys.stdout)
