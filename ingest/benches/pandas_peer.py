"""The peer of the ingest benchmark: the same job done the usual way with pandas —
read_csv every DOT export, unwrap SampleTimeFine, interpolate every channel linearly onto a
30 Hz grid. Prints the seconds it took (pandas + numpy on one core)."""
import pathlib
import sys
import time

import numpy as np
import pandas as pd


def main():
    files = sorted(pathlib.Path(sys.argv[1]).glob("*.csv"))
    t0 = time.perf_counter()
    for f in files:
        with open(f) as fh:
            skip = next(i for i, line in enumerate(fh) if line.startswith("PacketCounter"))
        df = pd.read_csv(f, skiprows=skip)
        stf = df["SampleTimeFine"].to_numpy(dtype=np.int64)
        steps = np.diff(stf) % (1 << 32)
        t = np.concatenate([[0], np.cumsum(steps)]) * 1e-6
        grid = np.arange(0.0, t[-1], 1.0 / 30.0)
        for col in df.columns[2:]:
            np.interp(grid, t, df[col].to_numpy(dtype=np.float64))
    print(f"{time.perf_counter() - t0:.4f}")


if __name__ == "__main__":
    main()
