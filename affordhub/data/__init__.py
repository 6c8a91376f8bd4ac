"""(current, goal) frame pairs cut from converted LeRobot datasets, and the hindsight relabelling that cuts them."""

from affordhub.data.pairs import FramePairDataset
from affordhub.data.relabel import PairGap, goal_candidate_offsets, hindsight_goal_frames, pick_goal_candidates

__all__ = ["FramePairDataset", "PairGap", "goal_candidate_offsets", "hindsight_goal_frames", "pick_goal_candidates"]
