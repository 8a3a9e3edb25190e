#!/usr/bin/env bash
# Cost per unit strain against rate (issue 23, BENCHMARKS.md): `foam bench` runs, one after
# another on one core of an otherwise idle machine, and AQS runs timed by `foam run`.
# bash docs/studies/cost/run.sh [FOAM_BINARY]   -> bench-*.md and aqs.csv beside this file
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
foam="${1:-target/release/foam}"
common=(--sizes 144 --phis 1 --seconds 0.1 --h-max 1e7)
# 144 and 900 bubbles, both forms, both methods, rates 1e-3 to 1e-7: strain 0.1 after 0.1
"$foam" bench "${common[@]}" --run-sizes 144,900 --rates 1e-3,1e-4,1e-5,1e-6,1e-7 \
    --methods rkc,ros34pw2 --dissipation mean-field,local --strain 0.1 --warmup 0.1 \
    > "$here/bench-144-900.md"
# 10^4 bubbles, each form's default method, rates 1e-3 and 1e-5: strain 0.01 after 0.01
"$foam" bench "${common[@]}" --run-sizes 10000 --rates 1e-3,1e-5 --methods rkc \
    --dissipation mean-field --strain 0.01 --warmup 0.01 > "$here/bench-10000-mean-field.md"
"$foam" bench "${common[@]}" --run-sizes 10000 --rates 1e-3,1e-5 --methods ros34pw2 \
    --dissipation local --strain 0.01 --warmup 0.01 > "$here/bench-10000-local.md"
# AQS by continuation, seed 1 from the packing (wall time includes the packing)
out="$(mktemp -d)"
echo "n_bubbles,dissipation,strain,wall_seconds,rhs_evaluations,wall_per_strain,rhs_per_strain" > "$here/aqs.csv"
for spec in 144:mean-field:0.5 144:local:0.5 900:mean-field:0.05 900:local:0.03; do
    IFS=: read -r n form strain <<< "$spec"
    "$foam" run -q --force --out "$out/r" --set system.n_bubbles="$n" --set shear.protocol=aqs \
        --set dynamics.dissipation="$form" --set shear.strain="$strain" --set shear.transient=0 \
        --set output.trajectory_interval=0 --set output.checkpoint_interval=0
    python3 - "$out/r/summary.json" "$n" "$form" "$strain" >> "$here/aqs.csv" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
strain = float(sys.argv[4])
print(f"{sys.argv[2]},{sys.argv[3]},{strain},{s['wall_seconds']:.2f},{s['rhs_evaluations']},"
      f"{s['wall_seconds'] / strain:.1f},{s['rhs_evaluations'] / strain:.0f}")
PY
done
rm -rf "$out"
