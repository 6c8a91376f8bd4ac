#!/bin/bash
# Session 25: `experiment table2 --budget full` with its defaults (the paper's learner, 300 episodes per row), the
# rows side by side (the default since session 23), in a fresh clone after `make install`, on the quiet 2-core machine.
cd /work/s25/clone
echo "start $(date -u +%FT%TZ) load $(cut -d' ' -f1-3 /proc/loadavg)"
( time .venv/bin/affordhub experiment table2 --out /work/s25/table2_full --budget full --workers 2 --no-progress ) 2>&1
echo "rc $? end $(date -u +%FT%TZ) load $(cut -d' ' -f1-3 /proc/loadavg)"
