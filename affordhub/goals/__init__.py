"""Goal samplers: models that imagine goal images o_g ~ p(o_g | o_1) for a scene.

Every sampler has the same small interface (`GoalSampler`), so exploration, evaluation grids and metrics take
any of them: the affordance policy (`type: affordance`), and the CVAE / Pix2Pix baselines. `load_goal_sampler`
loads one from a folder, the Hugging Face cache or the Hub, by the `type` in its `config.json`, or a written
control that learns nothing by name (`written:random-translation`, `RandomTranslationSampler`).
"""

from affordhub.goals.base import (
    GoalSampler,
    GoalSamplerError,
    goal_sampler_types,
    load_goal_sampler,
    load_written_sampler,
    register_goal_sampler,
    written_sampler_names,
)
from affordhub.goals.random_translation import RandomTranslationSampler

__all__ = [
    "GoalSampler",
    "GoalSamplerError",
    "RandomTranslationSampler",
    "goal_sampler_types",
    "load_goal_sampler",
    "load_written_sampler",
    "register_goal_sampler",
    "written_sampler_names",
]
