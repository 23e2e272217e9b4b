"""The export benchmark's peer: pyarrow writing the same shard tables (read into memory
first, not timed) as Arrow IPC files. Prints the seconds the writes took."""
import pathlib
import sys
import tempfile
import time

import pyarrow as pa
import pyarrow.ipc as ipc


def main():
    root = pathlib.Path(sys.argv[1])
    tables = [ipc.open_file(pa.memory_map(str(p))).read_all() for p in sorted(root.glob("shard-*/*.arrow"))]
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        for i, t in enumerate(tables):
            with pa.OSFile(f"{d}/{i}.arrow", "wb") as sink, ipc.new_file(sink, t.schema) as w:
                w.write_table(t)
        print(f"{time.perf_counter() - t0:.4f}")


if __name__ == "__main__":
    main()
