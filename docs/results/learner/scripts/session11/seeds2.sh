#!/bin/bash
# Session 11: seed 1 of the none and Pix2Pix rows, side by side.
cd /work/s11
export CODE=/work/gq/code11b TARGETS=goal SEED=1
./row2.sh none_wp_s1 none > row_none_wp_s1.log 2>&1 &
./row2.sh pix2pix_wp_s1 pix2pix:/work/s10/pix2pix/model > row_pix2pix_wp_s1.log 2>&1 &
wait
