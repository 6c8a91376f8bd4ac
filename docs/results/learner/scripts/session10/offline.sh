#!/bin/bash
# BUFFER OUT MODE: session 8's offline_bc.py on a session 10 buffer
cd /work/gq/code10b
export OMP_NUM_THREADS=1 PYTHONPATH=/work/gq/code10b PATH=/work/main/.venv/bin:$PATH
start=$(date +%s)
BC_SEED=${BC_SEED:-0} nice -n 5 python docs/results/learner/scripts/session8/offline_bc.py /work/s10/$1 /work/s10/$2 $3 0.005 0 > /work/s10/offline_$2.log 2>&1
echo "rc $? wall $(( $(date +%s) - start )) s" >> /work/s10/offline_$2.log
