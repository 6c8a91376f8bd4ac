"""(current, goal) frame pairs cut from converted LeRobot datasets, for training the affordance model."""

from affordhub.data.pairs import FramePairDataset, PairGap

__all__ = ["FramePairDataset", "PairGap"]
