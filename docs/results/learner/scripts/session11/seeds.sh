#!/bin/bash
# Session 11: seed 1 of the oracle_wp and ours_wp rows (after the fresh-clone demo), side by side.
cd /work/s11
export CODE=/work/gq/code11b TARGETS=goal SEED=1
while ! grep -q "^rc " /work/fresh11_demo.log; do sleep 10; done
./row2.sh oracle_wp_s1 oracle > row_oracle_wp_s1.log 2>&1 &
./row2.sh ours_wp_s1 ours:/work/gq/demo10/runs/prior/policy > row_ours_wp_s1.log 2>&1 &
wait
