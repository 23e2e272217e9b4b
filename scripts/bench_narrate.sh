#!/usr/bin/env bash
# `make bench-narrate`: `narrated narrate` on one simulated 60-minute, 15-sensor session,
# from the store, on this machine's cores — the issue's bound is 3 minutes on 2 cores
# (≥ 20× real time). The models are the demo's (`make demo` trains them, --quick): a
# quick model costs the same per event as a trained one of the same configuration, except
# that its captions may stop earlier or later (the cap is the config's). The session is
# simulated and ingested once into target/bench-data/narrate60/ (timed too).
set -euo pipefail
cd "$(dirname "$0")/.."
bin=target/debug/narrated
models=out/demo
for m in tokenizer segmenter narrator; do
  [ -f "$models/$m/report.json" ] || { echo "no $models/$m: run \`make demo\` first" >&2; exit 1; }
done
dir=target/bench-data/narrate60
mkdir -p "$dir"
if [ ! -d "$dir/raw/P01_s1" ]; then
  rm -rf "$dir/raw"
  "$bin" -q simulate --participants 1 --minutes 60 --seed 11 --no-video --no-audio --out "$dir/raw" >/dev/null
fi
if [ ! -d "$dir/store/P01_s1" ]; then
  /usr/bin/time -f "ingest: %e s wall, %M kB max RSS" "$bin" -q ingest "$dir/raw/P01_s1" --out "$dir/store" --no-transcribe
fi
rm -rf "$dir/narrated"
/usr/bin/time -f "narrate: %e s wall, %M kB max RSS" "$bin" narrate "$dir/store/P01_s1" \
  --segmenter "$models/segmenter" --narrator "$models/narrator" --out "$dir/narrated"
python3 - "$dir/narrated/summary.json" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
events = sum(s["sessions"].values())
print(f"{events} events; segmentation and captioning {s['seconds']:.1f} s "
      f"({3600 / s['seconds']:.1f}x real time for the 60-minute session)")
PY
