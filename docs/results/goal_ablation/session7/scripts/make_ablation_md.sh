#!/bin/bash
# rebuilds ablation.md from /work/gq (run from session7/ with the repo's venv python on PATH or PY set)
PY=${PY:-/work/main/.venv/bin/python}
{
  echo "# Session 7: passive data size, measured on 24 held-out scenes x 8 goals"
  echo
  echo "Sampling seed 0 (the session-6 command, one row per checkpoint):"
  echo
  $PY ../session6/scripts/s6table.py scripts/rows.tsv
  echo
  echo "The same checkpoints sampled with seeds 0, 1 and 2 (mean, and range in brackets):"
  echo
  $PY scripts/s7seeds.py scripts/seeds.tsv
  echo
  echo "Held-out bits per code / mean training bits per code over the 250 steps before (the held-out set is the same"
  echo "256 pairs in every run: the first held-out items, from sim400 and sim800s1):"
  echo
  $PY scripts/holdout_table.py "1200 episodes (pc_plan6)=pc_plan6" "3600 episodes (pc3600_plan6, from 1500: pc3600_plan6_3k)=pc3600_plan6_3k" \
    "9600 episodes (pc9600_plan6, from 3000: pc9600_plan6_5k)=pc9600_plan6_5k"
} > ablation.md
