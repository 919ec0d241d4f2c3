#!/bin/sh
# p2x's tour on TSPLIB ATSP instances against their published optima.
# usage: bench/atsp_optima.sh DIR [P2X]   (DIR holds TSPLIB's NAME.atsp files;
# instances not there are skipped)
dir=${1:?usage: bench/atsp_optima.sh DIR [P2X]}
p2x=${2:-target/release/p2x}
printf '%-8s %7s %7s %7s %9s\n' instance optimum p2x gap_% ms
for f in ftv33:1286 ftv38:1530 ftv47:1776 ft53:6905 ftv55:1608 ftv64:1839 ft70:38673 ftv70:1950 kro124p:36230 ftv170:2755 rbg323:1326 rbg358:1163 rbg403:2465 rbg443:2720; do
  n=${f%%:*}; opt=${f##*:}
  [ -f "$dir/$n.atsp" ] || continue
  "$p2x" tsp "$dir/$n.atsp" | sed 's/.*length \([0-9.]*\) in \([0-9.]*\) ms/\1 \2/' |
    awk -v n="$n" -v o="$opt" '{printf "%-8s %7d %7d %7.2f %9.1f\n", n, o, $1, 100 * ($1 - o) / o, $2}'
done
