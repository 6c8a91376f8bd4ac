#!/bin/bash
# Session 23: benchmarks/table2_rows.py on the quiet 2-core machine, one run after another (paper.log first; a
# light summary script, nice 19, ran beside its side-by-side half for about a minute).
cd /work/wt/s23
export PYTHONPATH=/work/wt/s23
(time .venv/bin/python benchmarks/table2_rows.py) > paper.log 2>&1
(time .venv/bin/python benchmarks/table2_rows.py --learner measured --updates-per-round 20) > measured.log 2>&1
(time .venv/bin/python benchmarks/table2_rows.py --episodes 120 --seeds 1) > paper120.log 2>&1
