"""Session 14: how many of a run's episodes (every STEP-th) had a goal read as a stack (goal_stack_base), place and
push chunks.   python count_goals.py RUN [STEP]"""
import sys, json, numpy as np
from pathlib import Path
from affordhub.exploration.buffer import EpisodeRecord
run = Path(sys.argv[1]); n = 0; c = {}
for p in sorted((run/"episodes").glob("episode_*.npz"))[::int(sys.argv[2]) if len(sys.argv)>2 else 1]:
    e = EpisodeRecord.load(p); n += 1
    m = e.metadata
    c["stack_base"] = c.get("stack_base", 0) + (m.get("goal_stack_base") is not None)
    c["place_chunks"] = c.get("place_chunks", 0) + bool(m.get("goal_place_chunks"))
    c["push_chunks"] = c.get("push_chunks", 0) + bool(m.get("goal_push_chunks"))
print(run.name, n, c, sorted(m.keys()))
