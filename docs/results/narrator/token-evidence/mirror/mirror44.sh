#!/usr/bin/env bash
# Session 44: the mirror-invariant memory (--recall-mirror) against the plain one (the nearest caption) on every tokenizer draw of P01-P03.
export OMP_NUM_THREADS=1
cd /work/acc/tokseed
for f in P01 P02 P03; do
  for t in /work/acc/tokens-$f /work/acc/tokseed/tokens-$f-s1-e10 /work/acc/tokseed/tokens-$f-s2-e10; do
    n=$(basename $t); [ "$n" = "tokens-$f" ] && n=tokens-$f-s0-e10
    /work/bin/narrated-44a -q eval tokens --tokens $t --data /work/acc/shards --split xs:fold=$f --consensus 0 --recall-mirror --json > mirror-$n.json 2> mirror-$n.err
    echo "$n rc=$?"
  done
done
