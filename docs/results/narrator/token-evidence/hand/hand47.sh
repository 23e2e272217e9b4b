#!/usr/bin/env bash
# Session 47: the handedness gate (--recall-hand) against the plain and mirrored memories
# (the nearest caption) on every tokenizer draw of P01-P03, each draw retrained on this
# machine (`train tokenizer --split xs:fold=F --epochs 10 --lr-factor 0.5 --lr-patience 3
# --seed S --threads 1`; every plain and mirrored figure reproduces ../consensus and
# ../mirror). The plain and mirrored runs are the same command without the flag and
# with --recall-mirror.
export OMP_NUM_THREADS=1
for f in P01 P02 P03; do
  for s in 0 1 2; do
    /work/bin/narrated-47h -q eval tokens --tokens /work/acc/tokens-$f-s$s --data /work/acc/shards \
      --split xs:fold=$f --consensus 0 --recall-hand --json > hand-tokens-$f-s$s-e10.json
  done
done
