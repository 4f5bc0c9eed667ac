#!/usr/bin/env bash
# Set-up command 1: install dependencies, build, and run the default case (the coarse pier).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/deps.sh
bash scripts/build.sh
./build/sabo run cases/pier/coarse.toml --out out/pier_coarse --plots "$@"
echo "sabo: output in $(pwd)/out/pier_coarse (report.html, run.json, particles.xdmf and open_in_paraview.py for ParaView, blocks.csv, forces.csv, bonds.csv, plots/)"
