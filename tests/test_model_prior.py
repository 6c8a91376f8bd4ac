"""The prior's KV-cached decoding matches full recomputation, and sampling is seeded and well-formed."""

import pytest
import torch

from affordhub.policies.affordance.prior import AffordancePrior, KVCache, PriorConfig, sample_from_logits
from affordhub.policies.affordance.prior_plan import change_plan

TINY = PriorConfig(vocab_size=32, num_codes=16, n_layer=2, n_head=4, n_embd=64, ffn_dim=128)


def make_prior(seed=0):
    torch.manual_seed(seed)
    return AffordancePrior(TINY).eval()


def test_cached_logits_equal_full_recomputation():
    prior = make_prior()
    tokens = torch.randint(0, TINY.vocab_size, (3, 2 * TINY.num_codes - 1))
    full = prior(tokens)
    cache = KVCache(TINY, 3, tokens.shape[1], "cpu", torch.float32)
    pieces = [prior(tokens[:, : TINY.num_codes], cache)]  # prefill the current codes
    pieces += [prior(tokens[:, i : i + 1], cache) for i in range(TINY.num_codes, tokens.shape[1])]
    torch.testing.assert_close(torch.cat(pieces, 1), full, atol=1e-5, rtol=1e-5)
    # a chunked prefill that starts mid-sequence uses the offset causal mask
    cache = KVCache(TINY, 3, tokens.shape[1], "cpu", torch.float32)
    chunked = torch.cat([prior(tokens[:, :5], cache), prior(tokens[:, 5:20], cache), prior(tokens[:, 20:], cache)], 1)
    torch.testing.assert_close(chunked, full, atol=1e-5, rtol=1e-5)


def test_sampled_codes_follow_the_cached_model_distribution():
    """Greedy cached sampling must equal greedy decoding by full recomputation, token by token."""
    prior = make_prior(1)
    current = torch.randint(0, TINY.vocab_size, (2, TINY.num_codes))
    sampled = prior.sample(current, num_samples=1, temperature=0)[:, 0]
    sequence = current
    for _ in range(TINY.num_codes):
        sequence = torch.cat([sequence, prior(sequence)[:, -1].argmax(-1, keepdim=True)], 1)
    assert torch.equal(sampled, sequence[:, TINY.num_codes :])


def test_sampling_is_seeded_and_shaped():
    prior = make_prior()
    current = torch.randint(0, TINY.vocab_size, (2, TINY.num_codes))
    a = prior.sample(current, 5, generator=torch.Generator().manual_seed(3))
    b = prior.sample(current, 5, generator=torch.Generator().manual_seed(3))
    c = prior.sample(current, 5, generator=torch.Generator().manual_seed(4))
    assert a.shape == (2, 5, TINY.num_codes) and a.dtype == torch.long
    assert torch.equal(a, b) and not torch.equal(a, c)
    assert a.min() >= 0 and a.max() < TINY.vocab_size


def test_top_k_and_top_p_restrict_the_support():
    logits = torch.tensor([[4.0, 3.0, 2.0, 1.0, 0.0]]).repeat(2000, 1)
    g = torch.Generator().manual_seed(0)
    assert set(sample_from_logits(logits, top_k=2, generator=g).tolist()) == {0, 1}
    # softmax of the logits: 0.636, 0.234, 0.086, ... -> top_p 0.8 keeps tokens 0 and 1
    assert set(sample_from_logits(logits, top_p=0.8, generator=g).tolist()) == {0, 1}
    assert set(sample_from_logits(logits, top_p=0.5, generator=g).tolist()) == {0}
    assert sample_from_logits(logits, temperature=0).eq(0).all()


def test_loss_covers_goal_codes_only():
    prior = make_prior()
    current = torch.randint(0, TINY.vocab_size, (2, TINY.num_codes))
    goal = torch.randint(0, TINY.vocab_size, (2, TINY.num_codes))
    logits = prior(torch.cat([current, goal], 1)[:, :-1])[:, TINY.num_codes - 1 :]
    expected = torch.nn.functional.cross_entropy(logits.reshape(-1, TINY.vocab_size), goal.reshape(-1))
    torch.testing.assert_close(prior.loss(current, goal), expected)


COPY = PriorConfig(vocab_size=32, num_codes=16, n_layer=2, n_head=4, n_embd=64, ffn_dim=128, copy_current=True)


def test_copy_path_keeps_the_cache_exact_and_returns_log_probabilities():
    torch.manual_seed(0)
    prior = AffordancePrior(COPY).eval()
    tokens = torch.randint(0, COPY.vocab_size, (3, 2 * COPY.num_codes - 1))
    full = prior(tokens)
    goal_part = full[:, COPY.num_codes - 1 :]
    torch.testing.assert_close(goal_part.exp().sum(-1), torch.ones(goal_part.shape[:2]))
    for chunks in ([COPY.num_codes, *[1] * (COPY.num_codes - 1)], [5, 15, 11]):
        cache = KVCache(COPY, 3, tokens.shape[1], "cpu", torch.float32)
        pieces, start = [], 0
        for size in chunks:
            pieces.append(prior(tokens[:, start : start + size], cache))
            start += size
        torch.testing.assert_close(torch.cat(pieces, 1), full, atol=1e-5, rtol=1e-5)


def test_an_open_copy_gate_reproduces_the_current_codes_and_a_closed_one_ignores_them():
    torch.manual_seed(0)
    prior = AffordancePrior(COPY).eval()
    current = torch.randint(0, COPY.vocab_size, (2, COPY.num_codes))
    with torch.no_grad():
        prior.copy_gate.weight.zero_()
        prior.copy_gate.bias.fill_(30.0)  # gate ~ 1: every goal cell copies its current cell
    goals = prior.sample(current, num_samples=4, generator=torch.Generator().manual_seed(0))
    assert torch.equal(goals, current[:, None].expand_as(goals))
    with torch.no_grad():
        prior.copy_gate.bias.fill_(-30.0)  # gate ~ 0: the Transformer's own distribution
        prior.aligned_embedding.weight.zero_()
        plain = AffordancePrior(TINY).eval()
        plain.load_state_dict(
            {k: v for k, v in prior.state_dict().items() if not k.startswith(("copy_gate", "aligned"))}
        )
    sequence = torch.cat([current, torch.randint(0, COPY.vocab_size, (2, COPY.num_codes - 1))], 1)
    torch.testing.assert_close(
        prior(sequence)[:, COPY.num_codes - 1 :],
        plain(sequence)[:, COPY.num_codes - 1 :].log_softmax(-1),
        atol=1e-5,
        rtol=1e-5,
    )


def test_copy_bias_opens_and_closes_the_gate_at_sampling():
    torch.manual_seed(0)
    prior = AffordancePrior(COPY).eval()
    current = torch.randint(0, COPY.vocab_size, (2, COPY.num_codes))
    with torch.no_grad():
        prior.copy_gate.weight.zero_()
        prior.copy_gate.bias.fill_(0.0)  # gate 1/2 as trained; the bias decides at sampling
    copied = prior.sample(current, num_samples=4, generator=torch.Generator().manual_seed(0), copy_bias=30.0)
    assert torch.equal(copied, current[:, None].expand_as(copied))
    sequence = torch.cat([current, torch.randint(0, COPY.vocab_size, (2, COPY.num_codes - 1))], 1)
    closed = prior(sequence, copy_bias=-30.0)[:, COPY.num_codes - 1 :]
    with torch.no_grad():
        prior.copy_gate.bias.fill_(-30.0)
    torch.testing.assert_close(closed, prior(sequence)[:, COPY.num_codes - 1 :])
    with pytest.raises(ValueError, match="copy path"):
        AffordancePrior(TINY).sample(current, copy_bias=-1.0)


PLAN = PriorConfig(vocab_size=32, num_codes=16, n_layer=2, n_head=4, n_embd=64, ffn_dim=128, plan_cells=3)


def plan_sequence(config, batch=3, seed=0):
    """A random [current ; plan ; goal] sequence whose plan names distinct cells then "none"."""
    g = torch.Generator().manual_seed(seed)
    n, p = config.num_codes, config.plan_cells
    current = torch.randint(0, config.vocab_size, (batch, n), generator=g)
    plan = torch.stack([torch.randperm(n, generator=g)[:p] for _ in range(batch)])
    plan[0, 1:] = n  # one row plans a single cell
    goal = torch.randint(0, config.vocab_size, (batch, n), generator=g)
    return current, plan, goal


@pytest.mark.parametrize("copy", [False, True])
def test_plan_tokens_keep_the_cache_exact(copy):
    config = PriorConfig(**{**PLAN.__dict__, "copy_current": copy})
    torch.manual_seed(0)
    prior = AffordancePrior(config).eval()
    tokens = torch.cat(plan_sequence(config), 1)[:, :-1]
    full = prior(tokens)
    n, p = config.num_codes, config.plan_cells
    # plan slots are predicted by the plan head (cells + none, the rest -inf), goal cells by the codebook's
    assert torch.isinf(full[:, n - 1 : n + p - 1, n + 1 :]).all() and torch.isfinite(full[:, n - 1, : n + 1]).all()
    for chunks in ([n, *[1] * (n + p - 1)], [5, n - 3, 4, n + p - 7]):
        cache = KVCache(config, 3, tokens.shape[1], "cpu", torch.float32)
        pieces, start = [], 0
        for size in chunks:
            pieces.append(prior(tokens[:, start : start + size], cache))
            start += size
        torch.testing.assert_close(torch.cat(pieces, 1), full, atol=1e-5, rtol=1e-5)


def test_plan_losses_are_the_cross_entropies_of_plan_and_goal():
    torch.manual_seed(0)
    prior = AffordancePrior(PLAN).eval()
    current, plan, goal = plan_sequence(PLAN)
    n, p = PLAN.num_codes, PLAN.plan_cells
    logits = prior(torch.cat([current, plan, goal], 1)[:, :-1])[:, n - 1 :]
    goal_loss, plan_loss = prior.losses(current, goal, plan)
    ce = torch.nn.functional.cross_entropy
    torch.testing.assert_close(plan_loss, ce(logits[:, :p].reshape(-1, logits.shape[-1]), plan.reshape(-1)))
    torch.testing.assert_close(goal_loss, ce(logits[:, p:].reshape(-1, logits.shape[-1]), goal.reshape(-1)))
    torch.testing.assert_close(prior.loss(current, goal, plan), goal_loss + plan_loss * p / n)
    with pytest.raises(ValueError, match="plans 3 cells"):
        prior.loss(current, goal)


def test_the_plan_changes_the_goal_distribution_of_the_cells_it_names():
    torch.manual_seed(0)
    prior = AffordancePrior(PLAN).eval()
    current, plan, goal = plan_sequence(PLAN)
    other = plan.clone()
    other[1] = plan[2]
    n = PLAN.num_codes
    a = prior(torch.cat([current, plan, goal], 1)[:, :-1])[:, n + PLAN.plan_cells - 1 :]
    b = prior(torch.cat([current, other, goal], 1)[:, :-1])[:, n + PLAN.plan_cells - 1 :]
    assert torch.equal(a[[0, 2]], b[[0, 2]]) and not torch.allclose(a[1], b[1])


def test_sampled_plans_name_distinct_cells_and_end_at_none():
    torch.manual_seed(0)
    prior = AffordancePrior(PLAN).eval()
    with torch.no_grad():
        prior.plan_query.weight.zero_(), prior.plan_query.bias.zero_(), prior.plan_none.weight.zero_()
        prior.plan_none.bias.zero_()  # uniform over the 16 cells and none
    current = torch.randint(0, PLAN.vocab_size, (4, PLAN.num_codes))
    cache = KVCache(PLAN, 400, prior.sequence_length - 1, "cpu", torch.float32)
    prompt = current.repeat_interleave(100, 0)
    logits = prior(prompt, cache)[:, -1]
    chosen = torch.empty(400, 0, dtype=torch.long)
    g = torch.Generator().manual_seed(0)
    for _ in range(PLAN.plan_cells):
        token = sample_from_logits(prior._plan_constraints(logits, chosen), generator=g)
        chosen = torch.cat([chosen, token[:, None]], 1)
        logits = prior(token[:, None], cache)[:, -1]
    none = PLAN.none_cell
    assert chosen.max() <= none and (chosen == none).any() and (chosen < none).all(1).any()
    for row in chosen.tolist():
        cells = [c for c in row if c != none]
        assert len(set(cells)) == len(cells)
        assert row == cells + [none] * (len(row) - len(cells))  # nothing but none after a none


def test_greedy_planned_sampling_equals_full_recomputation():
    torch.manual_seed(2)
    prior = AffordancePrior(PLAN).eval()
    current = torch.randint(0, PLAN.vocab_size, (2, PLAN.num_codes))
    sampled = prior.sample(current, num_samples=1, temperature=0)[:, 0]
    sequence = current
    for _ in range(PLAN.plan_cells):
        chosen = sequence[:, PLAN.num_codes :]
        logits = prior._plan_constraints(prior(sequence)[:, -1], chosen)
        sequence = torch.cat([sequence, logits.argmax(-1, keepdim=True)], 1)
    for _ in range(PLAN.num_codes):
        sequence = torch.cat([sequence, prior(sequence)[:, -1].argmax(-1, keepdim=True)], 1)
    assert torch.equal(sampled, sequence[:, PLAN.num_codes + PLAN.plan_cells :])


def test_change_plan_names_the_most_changed_cells_then_none():
    current = torch.zeros(2, 3, 16, 16)
    goal = current.clone()
    goal[0, :, 0:4, 4:8] = 1.0  # cell (0, 1): changed everywhere
    goal[0, :, 12:14, 12:16] = 1.0  # cell (3, 3): half changed
    goal[0, 0, 8:9, 0:1] = 1.0  # cell (2, 0): one channel of one pixel, below the threshold
    plan = change_plan(current, goal, (4, 4), cells=3, threshold=0.05)
    assert plan.tolist() == [[1, 15, 16], [16, 16, 16]]


def test_plan_keeps_rest_copies_every_cell_the_sampled_plan_does_not_name():
    torch.manual_seed(0)
    config = PriorConfig(**{**PLAN.__dict__, "plan_keeps_rest": True})
    prior = AffordancePrior(config).eval()
    with torch.no_grad():
        prior.plan_query.weight.zero_(), prior.plan_query.bias.zero_(), prior.plan_none.weight.zero_()
        prior.plan_none.bias.zero_()  # plans of every length
    current = torch.randint(0, config.vocab_size, (3, config.num_codes))
    goals = prior.sample(current, num_samples=50, generator=torch.Generator().manual_seed(0))
    kept = goals == current[:, None]
    # at most plan_cells cells of a goal differ from the scene, and some goals differ somewhere
    assert (~kept).sum(-1).max() <= config.plan_cells and (~kept).any()
    free = AffordancePrior(PLAN).eval()
    free.load_state_dict(prior.state_dict())
    unconstrained = free.sample(current, num_samples=50, generator=torch.Generator().manual_seed(0))
    assert (unconstrained != current[:, None]).sum(-1).max() > config.plan_cells
