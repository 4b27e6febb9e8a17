#!/usr/bin/env bash
# Makes the figures of docs/examples.md ("Tracks, animations and design plots") and of
# docs/top-down-design.md ("Seeing a study"):
#   pollination_tracked_fields.png   micro (300 robots tracked) | macro | micro - macro at t = 3 s
#   pollination_flight.gif           the tracked micro flight, frame by frame
#   sweep_k.png, sweep_k_v.png       macro sweeps of k, and of k and v under a flight-speed limit
#   optimize_k_convergence.png       a bounded (Brent) search over k, macro model
# Usage: bash docs/figures/visual.sh [WORK_DIR]   (runs in WORK_DIR, default a fresh temporary folder)
set -euo pipefail
figures="$(cd "$(dirname "$0")" && pwd)"
work="${1:-$(mktemp -d)}"
cd "$work"

adrswarm run pollination --model micro --seed 1 --track 300 -o micro.nc --overwrite --no-progress
adrswarm run pollination --model macro -o macro.nc --overwrite --no-progress
adrswarm plot micro.nc macro.nc -s B3 -s P2 -t 3 --no-masses -o "$figures/pollination_tracked"
adrswarm animate micro.nc -s B3 -s P2 --dpi 90 --fps 8 -o "$figures/pollination_flight.gif" --no-progress

adrswarm sweep pollination --vary k=1:15:2 --objective ratio@6.2 --no-cache -o sweep_k.nc --overwrite --no-progress
adrswarm plot sweep_k.nc -o "$figures/sweep_k"
mv "$figures/sweep_k_sweep.png" "$figures/sweep_k.png"
adrswarm sweep pollination --vary k=1:9:2 --vary v=4:12:2 --objective ratio@6.2 --max-flight-speed 16.4 \
  --no-cache -o sweep_k_v.nc --overwrite --no-progress
adrswarm plot sweep_k_v.nc -o "$figures/sweep_k_v"
mv "$figures/sweep_k_v_sweep.png" "$figures/sweep_k_v.png"
adrswarm optimize pollination --var k=1:15 --method bounded --budget 12 --objective ratio@6.2 --no-cache \
  -o optimize_k.nc --overwrite --no-progress
adrswarm plot optimize_k.nc -o "$figures/optimize_k"
echo "figures written to $figures (runs in $work)"
