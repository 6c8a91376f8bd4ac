#!/bin/bash
# Session 23: the small budget with rows side by side (the new default), main at 4842a84, the quiet machine.
cd /work/s23 && time /work/main/.venv/bin/affordhub experiment table2 --out /work/s23/table2_small --budget small --workers 2 --no-progress
