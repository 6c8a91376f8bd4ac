#!/bin/bash
# copies the session-7 measurements from the scratch folder /work/gq into this folder (run from session7/)
set -e
for folder in $(cut -f1 scripts/rows.tsv scripts/seeds.tsv | sort -u); do
  cp /work/gq/eval/$folder/ablation.json evals/$folder.json
done
for run in pc9600_plan6 pc9600_plan6_5k pc3600_plan6_3k; do
  [ -f /work/gq/runs/$run/metrics.jsonl ] || continue
  grep '"holdout"' /work/gq/runs/$run/metrics.jsonl > training/$run.holdout.jsonl
  [ -f /work/gq/runs/$run/summary.json ] && cp /work/gq/runs/$run/summary.json training/$run.summary.json
done
grep -v "Generating\|examples\|Copy data\|Validate\|^$" /work/gq/logs/moredata11.log > training/sim6000s3.simdata.log
