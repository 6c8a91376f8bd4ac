#!/bin/bash
# Session 12's 2,400-episode rows (300 per round, the same 2,400 updates as session 11's 800-episode rows), two at a
# time on the 2-core machine, after the demo (its prior is ours, its simulated data trains the CVAE and Pix2Pix) and
# the oracle row. The baselines train as session 10's baselines.sh did (1,500 steps, seed 0).
cd ${CODE:-/work/gq/code13}
export CODE=${CODE:-/work/gq/code13} OMP_NUM_THREADS=1 PYTHONPATH=${CODE:-/work/gq/code13} EPISODES=2400 PER_ROUND=300
ROW=docs/results/learner/scripts/session12/row.sh; LOG=/work/s12/logs
train() {
  start=$(date +%s)
  /work/main/.venv/bin/affordhub train $1 --dataset /work/s12/demo/data/sim --steps 1500 --seed 0 --out /work/s12/$1 --no-progress > $LOG/train_$1.log 2>&1
  echo "$1 rc $? wall $(( $(date +%s) - start )) s" >> $LOG/train_$1.log
}
while [ ! -f /work/s12/demo/runs/prior/policy/model.safetensors ] || ! grep -q "Demo finished" $LOG/demo.log; do sleep 20; done
( bash $ROW ours_x3 ours:/work/s12/demo/runs/prior/policy > $LOG/ours_x3.log 2>&1
  train pix2pix; bash $ROW pix2pix_x3 pix2pix:/work/s12/pix2pix/model > $LOG/pix2pix_x3.log 2>&1 ) &
while [ ! -f /work/s12/oracle_x3/timing.json ]; do sleep 20; done
( bash $ROW none_x3 none > $LOG/none_x3.log 2>&1
  train cvae; bash $ROW cvae_x3 cvae:/work/s12/cvae/model > $LOG/cvae_x3.log 2>&1
  bash $ROW curiosity_x3 curiosity > $LOG/curiosity_x3.log 2>&1 ) &
wait
