#!/bin/bash
while pgrep -f "t2small9q" >/dev/null; do sleep 15; done
(bash /work/gq/pw9.sh base; bash /work/gq/pw9.sh depth2 --set prior_n_layer=2) > /work/gq/pw9_a.log 2>&1 &
(bash /work/gq/pw9.sh depth8 --set prior_n_layer=8; bash /work/gq/pw9.sh width256 --set prior_n_embd=256 --set prior_ffn_dim=1024) > /work/gq/pw9_b.log 2>&1 &
wait
