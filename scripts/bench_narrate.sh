#!/usr/bin/env bash
# `make bench-narrate`: `narrated narrate` on one simulated 60-minute, 15-sensor session,
# from the store, on this machine's cores — the issue's bound is 3 minutes on 2 cores
# (≥ 20× real time). The models are the demo's (`make demo` trains them, --quick): a
# quick model costs the same per event as a trained one of the same configuration, except
# that its captions may stop earlier or later (the cap is the config's) and that fewer or
# more of them copy a recalled caption, which decides how many tokens a drafted decoding
# step yields. The session is simulated and ingested once into
# target/bench-data/narrate60/ (timed too).
#
# How many events a quick segmenter proposes depends on its few epochs (and on the CPU
# type: the same demo proposed 585 events on an AVX2 machine and 1 990 on an AVX-512
# one), and the captioning cost is per event. So the bound is measured on a fixed
# timeline too: the session's 558 scripted intervals (the simulator's truth, imported
# into a copy of the store, exported as a timeline and given with `--intervals`), the
# count a trained segmenter aims at; their classes are then scored against the truth's.
# The demo's own timeline is narrated beside it.
#
# Both prompt layouts, side by side: the demo's model (stages 2 and 3 trained jointly,
# the paper's layout) and one trained the same way with `--prompt positions-first`
# (trained once into the bench folder), whose shared start — the 15 positions — runs
# once per batch.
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
truth="$dir/truth.jsonl"
if [ ! -f "$truth" ]; then
  rm -rf "$dir/truth-store"
  mkdir -p "$dir/truth-store"
  cp -r "$dir/store/P01_s1" "$dir/truth-store/"
  "$bin" -q annotations import "$dir/truth-store/P01_s1" --format truth "$dir/raw/P01_s1/truth.json" \
    --annotator truth >/dev/null
  "$bin" -q annotations export "$dir/truth-store/P01_s1" --format timeline --out "$truth.part" >/dev/null
  mv "$truth.part" "$truth"
fi
pf="$dir/narrator-positions-first"
if [ ! -f "$pf/report.json" ]; then
  rm -rf "$pf"
  "$bin" -q train narrator --tokens "$models/tokens" --data "$models/shards-30hz" --split none \
    --quick --joint "$models/segmenter" --prompt positions-first --out "$pf" >/dev/null
fi
# The paper's layout once more with --draft 0 (one token a decoding step), side by side:
# the recalled captions as drafts change only the speed, and the captions are compared.
# The fixed timeline once more with the LM's products in bf16 (`--lm-precision bf16`),
# compared line by line with the f32 run. Last, the PyTorch peer (`benches/narrate.rs`):
# the demo's narrator on the fixed timeline, ours against transformers' `generate` on the
# same inputs (BENCH_NARRATE_PEER_EVENTS: an evenly spread subset; default all).
# BENCH_NARRATE_RUNS picks some of the runs (default: all six).
ran=""
for run in ${BENCH_NARRATE_RUNS:-truth truth-bf16 paper positions-first paper-draft0 peer}; do
  if [ "$run" = peer ]; then
    echo "== peer"
    if [ ! -f "$dir/tokens/tokens.json" ]; then
      rm -rf "$dir/shards" "$dir/tokens"
      "$bin" -q export "$dir/store/P01_s1" --out "$dir/shards"
      "$bin" -q tokenize --model "$models/tokenizer" --data "$dir/shards" --out "$dir/tokens"
    fi
    scripts/cargo.sh bench --bench narrate --profile dev --locked -q -- \
      "$models/narrator" "$dir/tokens" "$truth" ${BENCH_NARRATE_PEER_EVENTS:-}
    continue
  fi
  narrator="$models/narrator"
  [ "$run" != positions-first ] || narrator="$pf"
  extra=()
  [ "$run" != paper-draft0 ] || extra=(--draft 0)
  [ "$run" != truth ] || extra=(--intervals "$truth")
  [ "$run" != truth-bf16 ] || extra=(--intervals "$truth" --lm-precision bf16)
  echo "== $run"
  ran+=" $run"
  rm -rf "$dir/narrated-$run"
  /usr/bin/time -f "narrate: %e s wall, %M kB max RSS" "$bin" -q narrate "$dir/store/P01_s1" \
    --model "$narrator" "${extra[@]}" --out "$dir/narrated-$run"
  python3 - "$dir/narrated-$run" <<'PY'
import json, sys, pathlib
d = pathlib.Path(sys.argv[1])
s = json.load(open(d / "summary.json"))
events = sum(s["sessions"].values())
words = [len(json.loads(l)["caption"].split()) for f in d.glob("*.jsonl") for l in open(f)]
what = "captioning the given intervals" if s.get("intervals") else "segmentation and captioning"
print(f"{events} events, {sum(words) / max(len(words), 1):.1f} words a caption; {what} "
      f"{s['seconds']:.1f} s ({3600 / s['seconds']:.1f}x real time for the 60-minute session)")
PY
done
if [[ " $ran " == *" truth "* ]]; then
  echo "== the truth run's classes against the truth"
  "$bin" -q eval classes --gt "$truth" --pred "$dir/narrated-truth/P01_s1.jsonl" | sed -n 1,3p
fi
if [[ " $ran " == *" truth "* && " $ran " == *" truth-bf16 "* ]]; then
  echo "== the bf16 run's classes against the truth"
  "$bin" -q eval classes --gt "$truth" --pred "$dir/narrated-truth-bf16/P01_s1.jsonl" | sed -n 1,3p
  python3 - "$dir/narrated-truth" "$dir/narrated-truth-bf16" <<'PY'
import json, sys, pathlib
a, b = ([json.loads(l) for f in sorted(pathlib.Path(d).glob("*.jsonl")) for l in open(f)]
        for d in sys.argv[1:])
same = sum(x["caption"] == y["caption"] for x, y in zip(a, b))
cls = sum(x["class_key"] == y["class_key"] for x, y in zip(a, b))
print(f"f32 and bf16 timelines: {same} of {max(len(a), len(b))} captions the same, {cls} classes")
PY
fi
[[ " $ran " == *" paper "* && " $ran " == *" paper-draft0 "* ]] || exit 0
python3 - "$dir/narrated-paper" "$dir/narrated-paper-draft0" <<'PY'
import json, sys, pathlib
a, b = ([json.loads(l) for f in sorted(pathlib.Path(d).glob("*.jsonl")) for l in open(f)]
        for d in sys.argv[1:])
same = sum(x == y for x, y in zip(a, b))
print(f"drafted and one-token-a-step timelines: {same} of {max(len(a), len(b))} lines the same")
PY
