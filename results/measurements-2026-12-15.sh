#!/usr/bin/env bash
# Quiet-machine measurements for issue #16; every figure with its command and the machine's state.
set -u
K=/work/main/target/release/kmpc
R=/work/main/results
cd /work/measure
stamp() { echo "== $(date -u +%FT%TZ) load $(cut -d' ' -f1-3 /proc/loadavg) steal $(awk '/^cpu[01] /{print $1":"$9}' /proc/stat | tr '\n' ' ')"; }
stamp > machine.log
$K bench --methods lhs-cr100,lhs-cr70,ll,nl --backends active-set,clarabel --repeats 5 --out $R/bench-active-set > bench.log 2>&1
stamp >> machine.log
B=0.05,0.1,0.2,0.5,1,2,5,10,20,50,inf
$K sweep --methods lhs-cr100,ll,nl --resolution 6x6 --budget-ms $B --out $R/budget-paper > budget-paper.log 2>&1
stamp >> machine.log
$K sweep --methods nl --backend active-set --resolution 6x6 --budget-ms $B --out $R/budget-paper-nl-active-set > budget-paper-nl-as.log 2>&1
stamp >> machine.log
$K sweep --methods lhs-cr70,lhs-cr100,ll,nl --grid frontier --resolution 8x6 --budget-ms $B --out $R/budget-frontier > budget-frontier.log 2>&1
stamp >> machine.log
$K sweep --methods nl --backend active-set --grid frontier --resolution 8x6 --budget-ms $B --out $R/budget-frontier-nl-active-set > budget-frontier-nl-as.log 2>&1
stamp >> machine.log
for T in 0.02:20 0.05:50 0.1:100; do
  t=${T%%:*}; ms=${T##*:}
  for G in paper:6x6 frontier:8x6; do
    g=${G%%:*}; res=${G##*:}
    $K sweep --methods lhs-cr100,lhs-cr70,ll,ltf,nl --t-update $t --budget-ms $ms,inf --grid $g --resolution $res --out $R/tupdate-$g-$t > tupdate-$g-$t.log 2>&1
    stamp >> machine.log
  done
done
echo DONE >> machine.log
