#!/usr/bin/env bash
# Arm-activity gate against the simulator's handedness: 12 sets of 8 participants.
b=/work/bin/narrated-46j
for m in 4 2; do
for seed in 101 102 103 104 105 106 107 108 109 110 111 112; do
  d=/work/exp/sw/m$m-s$seed; rm -rf $d; mkdir -p $d
  $b -q simulate --participants 8 --minutes $m --seed $seed --no-video --no-audio --out $d/raw >/dev/null
  $b -q ingest $d/raw/P* --out $d/store --no-transcribe >/dev/null 2>&1
  $b -q export $d/store --out $d/shards >/dev/null 2>&1
  echo "== minutes $m seed $seed"; python3 /work/main/examples/narrator/arm_activity.py $d/shards $d/raw
  rm -rf $d/store $d/raw/*/*.csv
done; done
