"""The `affordance` policy: VQ-VAE + autoregressive Transformer affordance model (Bharadhwaj et al., 2023).

Importing this package registers the `affordance` type with LeRobot's config registry and restricts saved
processor pipelines to registered steps (`affordhub.policies.processor_steps`); the model classes
(torch-heavy) load on first use:

    from affordhub.policies.affordance import AffordanceConfig, AffordancePolicy
"""

from affordhub.policies import processor_steps

from .configuration_affordance import PRESETS, AffordanceConfig

processor_steps.install()  # saved pipelines may name registered processor steps only

__all__ = ["PRESETS", "AffordanceConfig", "AffordancePolicy", "make_affordance_pre_post_processors"]


def __getattr__(name: str):
    if name == "AffordancePolicy":
        from .modeling_affordance import AffordancePolicy

        return AffordancePolicy
    if name == "make_affordance_pre_post_processors":
        from .processor_affordance import make_affordance_pre_post_processors

        return make_affordance_pre_post_processors
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
