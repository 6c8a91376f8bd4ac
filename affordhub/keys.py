"""Feature keys of affordhub's batches, datasets and environments: lerobot's own constants, plus the goal.

from affordhub.keys import ACTION, OBS_GOAL_IMAGE, OBS_IMAGE, OBS_STATE
"""

from lerobot.utils.constants import ACTION, OBS_IMAGE, OBS_IMAGES, OBS_STATE, OBS_STR

OBS_GOAL_IMAGE = f"{OBS_STR}.goal_image"  # the goal o_g beside the current frame o_c (lerobot has no goal key)

__all__ = ["ACTION", "OBS_GOAL_IMAGE", "OBS_IMAGE", "OBS_IMAGES", "OBS_STATE"]
