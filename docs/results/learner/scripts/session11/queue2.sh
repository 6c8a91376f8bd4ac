#!/bin/bash
# Session 11, second half of the queue: after the none / curiosity rows, the CVAE and Pix2Pix rows with
# --waypoint-targets goal (the configuration of the oracle_wp and ours_wp rows; for none and curiosity, whose goals
# show no move, goal and goal_pick give the same episodes).
cd /work/s11
export CODE=/work/gq/code11b TARGETS=goal
while [ ! -f none_pick/timing.json ]; do sleep 20; done
./row2.sh cvae_wp cvae:/work/s10/cvae/model > row_cvae_wp.log 2>&1 &
while [ ! -f curiosity_pick/timing.json ]; do sleep 20; done
./row2.sh pix2pix_wp pix2pix:/work/s10/pix2pix/model > row_pix2pix_wp.log 2>&1 &
wait
