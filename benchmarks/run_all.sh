#!/usr/bin/env bash
# The whole benchmark suite with one command (about 3 hours on 2 idle cores; the 40,000-grain
# scale runs are 40 minutes of it). Each script writes its table and plots into
# benchmarks/results/; RESULTS.md summarises them.
set -euo pipefail
cd "$(dirname "$0")"
python3 paper_cell.py
python3 overhead.py --repeat 3 --set shear.axial_strain_end=0.03
python3 accuracy.py --set cell.n_grains=1000 --set shear.axial_strain_end=0.05
python3 accuracy_micp.py --jobs 1 --strain 0.03
python3 scale.py --sizes 500 2500 10000 --chunks 3 --chunk-steps 500 --replace
python3 scale.py --sizes 40000 --chunks 3 --chunk-steps 500 \
    --set consolidation.max_steps=80000 --set consolidation.vel_max=2.0
python3 parallel.py --sizes 2500 10000 --strain 0.03 --replace
