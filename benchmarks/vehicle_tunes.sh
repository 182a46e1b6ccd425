#!/usr/bin/env bash
# Cold default tunes of the vehicle scenarios, each after the default robust tune in the same shell,
# with the ratio to it (issue 32's target: under 3 minutes and within 2x robust).
#   bash benchmarks/vehicle_tunes.sh [scenario ...]     (default: missile missile-envelope missile-envelope-alpha winged-cone)
set -uo pipefail
J=${JDSMC:-$(command -v jdsmc || echo .venv/bin/jdsmc)}
OUT=$(mktemp -d)
export JDSMC_XLA_CACHE="$OUT/xla-cache"   # cold: an empty compilation cache
scenarios=("$@")
[ ${#scenarios[@]} -eq 0 ] && scenarios=(missile missile-envelope missile-envelope-alpha winged-cone)
timed() {  # seconds of one default tune
  local t0 t1
  t0=$(date +%s.%N)
  "$J" tune --scenario "$1" --out "$OUT/$1" > "$OUT/$1.log" 2>&1 || { echo "tune of $1 failed: $OUT/$1.log" >&2; return 1; }
  t1=$(date +%s.%N)
  python3 -c "print(f'{$t1 - $t0:.1f}')"
}
robust=$(timed robust) || exit 1
echo "robust             ${robust} s   1"
for s in "${scenarios[@]}"; do
  w=$(timed "$s") || continue
  python3 -c "w, r = $w, $robust; print(f'{\"$s\":18s} {w} s   {w / r:.2f}x robust   under 3 min: {\"met\" if w < 180 else \"not met\"}; within 2x: {\"met\" if w / r <= 2 else \"not met\"}')"
done
echo "logs and runs: $OUT"
