#!/bin/bash
# The session 11 goal_pick rows, two at a time (after the first two rows finish).
cd /work/s11
export CODE=/work/gq/code11b TARGETS=goal_pick
while [ ! -f oracle_wp/timing.json ] || [ ! -f ours_wp/timing.json ]; do sleep 20; done
run() { ./row2.sh $1 $2 > row_$1.log 2>&1; }
( run oracle_pick oracle; run none_pick none; run cvae_pick cvae:/work/s10/cvae/model ) &
( run ours_pick ours:/work/gq/demo10/runs/prior/policy; run curiosity_pick curiosity; run pix2pix_pick pix2pix:/work/s10/pix2pix/model ) &
wait
