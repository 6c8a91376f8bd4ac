#!/bin/bash
# Session 22: the `full` budget exactly as the README gives it, in a fresh clone of main (865c299), nothing else
# running on the 2-core machine. Writes walls.txt (install and table2 seconds, exit status); the stage lines of the
# log are stages.log here, and the run's table2.md / table2.json / learning_curves.png / goals_all.png /
# table2_state.json were copied from OUT.
set -e
OUT=${OUT:-/work/s22/table2_full}
CLONE=${CLONE:-/work/s22/clone}
git clone -q /work/main "$CLONE" && cd "$CLONE"
start=$(date +%s)
make install > "$(dirname "$OUT")/install.log" 2>&1
mid=$(date +%s)
set +e
.venv/bin/affordhub experiment table2 --out "$OUT" --budget full --workers 2 --no-progress > "$OUT.log" 2>&1
rc=$?
end=$(date +%s)
echo "install_s=$((mid - start)) table2_s=$((end - mid)) rc=$rc" > "$OUT.walls"
