"""What one decoding step of the prior costs, counted (not timed): one forward pass per goal token, the cache
written in place, and no concatenation, copy of the cache or device sync per step."""

import pytest
import torch
from torch.utils._python_dispatch import TorchDispatchMode

from affordhub.policies.affordance.prior import AffordancePrior, KVCache, PriorConfig

TINY = PriorConfig(vocab_size=32, num_codes=16, n_layer=2, n_head=4, n_embd=64, ffn_dim=128)
# ops that copy whole tensors or wait for the device; none belongs in a goal token's decoding step
WASTEFUL_OPS = {"cat", "nonzero", "masked_select", "clone", "_local_scalar_dense"}


class OpCounter(TorchDispatchMode):
    """Counts the aten ops run inside it by name (`aten.cat.default` -> "cat")."""

    def __init__(self):
        super().__init__()
        self.counts: dict[str, int] = {}

    def __torch_dispatch__(self, func, types, args=(), kwargs=None):
        name = func.overloadpacket.__name__
        self.counts[name] = self.counts.get(name, 0) + 1
        return func(*args, **(kwargs or {}))


def make_prior(config=TINY):
    torch.manual_seed(0)
    return AffordancePrior(config).eval()


@pytest.mark.parametrize("config", [TINY, PriorConfig(**{**TINY.__dict__, "copy_current": True})])
def test_a_decoding_step_writes_the_cache_in_place_without_concatenating_or_syncing(config):
    prior = make_prior(config)
    n = config.num_codes
    cache = KVCache(config, 3, 2 * n - 1, "cpu", torch.float32)
    addresses = (cache.data.data_ptr(), cache.tokens.data_ptr())
    with torch.no_grad():
        prior(torch.randint(0, config.vocab_size, (3, n)), cache)
        for step in range(4):
            with OpCounter() as counter:
                logits = prior(torch.randint(0, config.vocab_size, (3, 1)), cache)
            assert logits.shape == (3, 1, prior.logits_width)
            wasted = {op: count for op, count in counter.counts.items() if op in WASTEFUL_OPS}
            assert not wasted, f"decoding step {step}: {wasted}"
            # one K/V write per layer and one token write: nothing grows or moves the cache
            assert counter.counts.get("copy_", 0) == 2 * config.n_layer + 1
    assert (cache.data.data_ptr(), cache.tokens.data_ptr()) == addresses
    assert cache.length == n + 4


def test_sampling_runs_the_model_once_per_goal_token():
    prior = make_prior()
    calls = []
    prior.register_forward_hook(lambda module, inputs, output: calls.append(inputs[0].shape[1]))
    prior.sample(torch.randint(0, TINY.vocab_size, (2, TINY.num_codes)), num_samples=3)
    # the prefill of the current codes once, then one token per goal code but the last
    assert calls == [TINY.num_codes] + [1] * (TINY.num_codes - 1)
