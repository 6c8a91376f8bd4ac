"""The prior's move goal: targets read from pixels, the move applied to codes, training and seeded sampling."""

from dataclasses import replace

import pytest
import torch

from affordhub.policies.affordance.configuration_affordance import AffordanceConfig
from affordhub.policies.affordance.modeling_affordance import AffordancePolicy
from affordhub.policies.affordance.prior import AffordancePrior, PriorConfig
from affordhub.policies.affordance.prior_plan import apply_move, footprint_scores, move_offsets, move_plan, object_cells

TABLE = torch.tensor([0.45, 0.38, 0.3])
MOVE = PriorConfig(vocab_size=32, num_codes=16, n_layer=2, n_head=4, n_embd=64, ffn_dim=128, plan_cells=3,
                   move_radius=2)  # fmt: skip


def table_image(size=32):
    return TABLE[:, None, None].expand(3, size, size).clone()


def with_square(image, top, left, side=6, color=(0.9, 0.1, 0.1)):
    image = image.clone()
    image[:, top : top + side, left : left + side] = torch.tensor(color)[:, None, None]
    return image


def offset_index(dy, dx, radius):
    return (dy + radius) * (2 * radius + 1) + dx + radius


def test_move_offsets_are_row_major_from_minus_r_to_r():
    offsets = move_offsets(1)
    assert offsets.tolist() == [[-1, -1], [-1, 0], [-1, 1], [0, -1], [0, 0], [0, 1], [1, -1], [1, 0], [1, 1]]
    assert offsets[offset_index(1, -1, 1)].tolist() == [1, -1]


def test_move_plan_names_the_moved_objects_cells_and_its_displacement_in_cells():
    # 32 px, a 4 x 4 grid of 8 px cells; a red 6 px square at rows 4-9, columns 3-8: 20 of its pixels in cell 0,
    # 10 in cell 4 (below), 4 in cell 1 (right), 2 in cell 5
    start = with_square(table_image(), 4, 3)
    other = with_square(start, 20, 20, color=(0.1, 0.2, 0.9))  # a blue one that stays
    moved = with_square(with_square(table_image(), 20, 11), 20, 20, color=(0.1, 0.2, 0.9))  # red: +16 px, +8 px
    tokens = move_plan(torch.stack([other, other]), torch.stack([moved, other]), (4, 4), cells=3, radius=2)
    assert tokens[0, :3].tolist() == [0, 4, 1]  # most-covered first
    assert tokens[0, 3].item() == offset_index(2, 1, 2)
    assert tokens[1].tolist() == [16, 16, 16, offset_index(0, 0, 2)]  # nothing moved: no cells, no offset


def test_move_plan_follows_a_stacked_object_onto_the_other():
    start = with_square(with_square(table_image(), 2, 2), 18, 18, color=(0.1, 0.2, 0.9))
    stacked = with_square(with_square(table_image(), 18, 18, color=(0.1, 0.2, 0.9)), 18, 18)  # red covers blue
    tokens = move_plan(start[None], stacked[None], (4, 4), cells=3, radius=2)
    assert tokens[0, :3].tolist() == [0, 16, 16]  # the red square lies in cell 0 only
    assert tokens[0, 3].item() == offset_index(2, 2, 2)


def cells_mask(*cells, n=16):
    mask = torch.zeros(1, n, dtype=torch.bool)
    mask[0, list(cells)] = True
    return mask


def test_apply_move_empties_the_cells_then_writes_their_codes_at_the_new_place():
    current = torch.tensor([[7] * 16])
    current[0, [0, 1, 4]] = torch.tensor([1, 2, 3])
    goal = apply_move(current, cells_mask(0, 1, 4), torch.tensor([offset_index(1, 2, 2)]), (4, 4), radius=2)
    expected = torch.full((1, 16), 7)
    expected[0, [6, 7, 10]] = torch.tensor([1, 2, 3])
    assert goal.tolist() == expected.tolist()
    # a move onto the object's own old cells; off the grid, a cell is dropped
    goal = apply_move(current, cells_mask(0, 1), torch.tensor([offset_index(0, 1, 2)]), (4, 4), 2)
    assert goal[0, :3].tolist() == [7, 1, 2]
    goal = apply_move(current, cells_mask(1), torch.tensor([offset_index(0, 2, 2)]), (4, 4), 2)
    assert goal[0, 1].item() == 7 and goal[0, 3].item() == 2 and (goal != current).sum().item() == 2


def test_object_cells_grow_the_named_cells_to_whole_objects():
    current = torch.full((2, 16), 7)  # table code 7; an object on cells 0, 1, 5 and one on cell 15
    current[:, [0, 1, 5, 15]] = torch.tensor([1, 2, 3, 4])
    plan = torch.tensor([[1, 16, 16], [16, 16, 16]])
    assert object_cells(current, plan, (4, 4)).tolist() == [
        cells_mask(0, 1, 5)[0].tolist(),
        [False] * 16,  # a plan of "none" moves nothing
    ]
    # a named cell of bare table, even next to an object, moves nothing
    assert not object_cells(current[:1], torch.tensor([[10, 16, 16]]), (4, 4)).any()
    # a plan that names cells of both objects moves only the one it names first (bare table before it is skipped)
    both = torch.tensor([[10, 15, 0], [5, 15, 16]])
    assert object_cells(current, both, (4, 4)).tolist() == [cells_mask(15)[0].tolist(), cells_mask(0, 1, 5)[0].tolist()]


def test_move_losses_train_the_plan_and_the_offset_and_greedy_sampling_applies_the_learned_move():
    torch.manual_seed(0)
    prior = AffordancePrior(MOVE)
    current = torch.full((2, 16), 7)  # the table's code 7; objects on cells 5-6 and 0 in both scenes
    current[:, [0, 5, 6]] = torch.tensor([[1, 2, 3], [4, 5, 6]])
    tokens = torch.tensor([[5, 6, 16, offset_index(1, 1, 2)], [0, 16, 16, offset_index(2, 0, 2)]])
    with pytest.raises(ValueError, match="moves 3 cells"):
        prior.losses(current, current, tokens[:, :3])
    optimizer = torch.optim.Adam(prior.parameters(), lr=3e-3)
    first = None
    for _ in range(150):
        offset_loss, plan_loss = prior.losses(current, current, tokens)
        loss = prior.combined_loss(offset_loss, plan_loss)
        first = first if first is not None else loss.item()
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    assert loss.item() < 0.05 * first
    prior.eval()
    goals = prior.sample(current, num_samples=2, temperature=0)
    expected = apply_move(current, object_cells(current, tokens[:, :3], (4, 4)), tokens[:, 3], (4, 4), 2)
    assert torch.equal(goals, expected[:, None].expand(2, 2, 16))
    assert (goals[0, 0, [10, 11]] == torch.tensor([2, 3])).all() and goals[1, 0, 8].item() == 4


def test_sampled_offsets_keep_the_named_cells_on_the_grid():
    torch.manual_seed(1)
    prior = AffordancePrior(MOVE).eval()
    moving = torch.cat([cells_mask(3), cells_mask(12, 13)])  # top-right corner; bottom-left corner and its neighbour
    inside = prior._offsets_inside(moving)[:, : MOVE.num_offsets]
    dy, dx = move_offsets(2).unbind(-1)
    assert inside[0].tolist() == ((dy >= 0) & (dx <= 0)).tolist()
    assert inside[1].tolist() == ((dy <= 0) & (dx >= 0) & (dx <= 2)).tolist()
    current = torch.randint(0, MOVE.vocab_size, (3, 16))
    goals = prior.sample(current, num_samples=8, generator=torch.Generator().manual_seed(0))
    again = prior.sample(current, num_samples=8, generator=torch.Generator().manual_seed(0))
    assert torch.equal(goals, again)
    for row, samples in zip(current, goals):  # every goal keeps the scene's codes, moved, on the table's
        table = row.mode().values
        for sample in samples:
            assert set(sample.tolist()) <= set(row.tolist())
            assert sorted(c for c in sample.tolist() if c != table) <= sorted(c for c in row.tolist() if c != table)


def test_a_move_policy_round_trips_through_save_and_load(tmp_path):
    config = AffordanceConfig(stage="prior", vq_local_codes=True, prior_plan_cells=4, prior_move_radius=3)
    assert config.matching_preset() is None
    policy = AffordancePolicy(config).eval()
    assert not policy.prior.config.copy_current  # a move has no goal codes to copy
    images = torch.rand(2, 3, 64, 64)
    loss, metrics = policy.forward({"observation.image": images, "observation.goal_image": images})
    assert torch.isfinite(loss) and set(metrics) == {"offset_bits", "plan_bits"}
    policy.save_pretrained(tmp_path)
    card = (tmp_path / "README.md").read_text()
    assert "[current codes ; plan], then a move" in card and "5 decoding steps per goal" in card  # 4 cells + offset
    loaded = AffordancePolicy.from_pretrained(tmp_path).eval()
    sample = {"generator": torch.Generator().manual_seed(3)}
    torch.testing.assert_close(policy.sample_goals(images, 2, **sample), loaded.sample_goals(
        images, 2, generator=torch.Generator().manual_seed(3)))  # fmt: skip


def test_a_move_needs_a_plan():
    with pytest.raises(ValueError, match="needs a change plan"):
        AffordanceConfig(prior_move_radius=2)


POINTER = PriorConfig(vocab_size=32, num_codes=16, n_layer=2, n_head=4, n_embd=64, ffn_dim=128, plan_cells=3,
                      move_radius=2, move_pointer=True)  # fmt: skip


def stack_pairs(batch, generator):
    """Current codes of a 4 x 4 grid (table code 0) with a one-cell object A (codes 1-5) and B (codes 6-10) at most
    2 cells apart each way; move tokens [A's cell, none, none, the offset that puts A on B] (a stack)."""
    current = torch.zeros(batch, 16, dtype=torch.long)
    plan = torch.full((batch, 4), 16, dtype=torch.long)
    for row in range(batch):
        while True:
            a, b = torch.randint(0, 16, (2,), generator=generator).tolist()
            dy, dx = b // 4 - a // 4, b % 4 - a % 4
            if a != b and abs(dy) <= 2 and abs(dx) <= 2:
                break
        current[row, a] = 1 + int(torch.randint(0, 5, (1,), generator=generator))
        current[row, b] = 6 + int(torch.randint(0, 5, (1,), generator=generator))
        plan[row, 0], plan[row, 3] = a, offset_index(dy, dx, 2)
    return current, plan


def offset_loss_after_training(config, steps=150, pairs=stack_pairs):
    torch.manual_seed(0)
    prior = AffordancePrior(config)
    optimizer = torch.optim.Adam(prior.parameters(), lr=3e-3)
    data = torch.Generator().manual_seed(0)
    for _ in range(steps):
        current, plan = pairs(32, data)
        loss = prior.combined_loss(*prior.losses(current, current, plan))
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    current, plan = pairs(256, torch.Generator().manual_seed(1))  # unseen pairs
    with torch.no_grad():
        return prior.eval().losses(current, current, plan)[0].item()


def test_the_destination_pointer_learns_to_stack_where_the_offset_head_does_not():
    # "put A on B" asks for B's position relative to A's: the pointer reads it at B's cell
    with_pointer, plain = offset_loss_after_training(POINTER), offset_loss_after_training(MOVE)
    assert with_pointer < 0.5 and plain > 2 * with_pointer, (with_pointer, plain)


def square_stack_pairs(batch, generator, side=6, radius=2):
    """2x2 objects A (codes 1-5) and B (codes 6-10) on a side x side grid (table code 0), at least 2 cells apart one
    way; move tokens [A's four cells in a random order, the offset that puts A exactly on B] (a stack)."""
    n = side * side
    current = torch.zeros(batch, n, dtype=torch.long)
    plan = torch.full((batch, 5), n, dtype=torch.long)
    for row in range(batch):
        while True:
            ay, ax, by, bx = torch.randint(0, side - 1, (4,), generator=generator).tolist()
            dy, dx = by - ay, bx - ax
            if max(abs(dy), abs(dx)) >= 2 and abs(dy) <= radius and abs(dx) <= radius:
                break
        a = [(ay + i) * side + ax + j for i in (0, 1) for j in (0, 1)]
        b = [(by + i) * side + bx + j for i in (0, 1) for j in (0, 1)]
        current[row, a] = 1 + torch.randint(0, 5, (4,), generator=generator)
        current[row, b] = 6 + torch.randint(0, 5, (4,), generator=generator)
        plan[row, :4] = torch.tensor(a)[torch.randperm(4, generator=generator)]
        plan[row, 4] = offset_index(dy, dx, radius)
    return current, plan


def test_the_footprint_pointer_stacks_whole_objects_where_one_cell_does_not():
    # the plan names A's cells in any order: where its first cell lands says only roughly where A lands, the
    # footprint's mean is highest where all of A covers B
    config = PriorConfig(vocab_size=32, num_codes=36, n_layer=2, n_head=4, n_embd=64, ffn_dim=128, plan_cells=4,
                         move_radius=2, move_pointer=True, move_footprint=True)  # fmt: skip
    footprint = offset_loss_after_training(config, steps=60, pairs=square_stack_pairs)
    one_cell = offset_loss_after_training(replace(config, move_footprint=False), steps=60, pairs=square_stack_pairs)
    assert footprint < 0.05 and one_cell > 5 * footprint, (footprint, one_cell)
    with pytest.raises(ValueError, match="prior_move_footprint needs the destination pointer"):
        AffordanceConfig(vq_local_codes=True, prior_plan_cells=4, prior_move_radius=3, prior_move_footprint=True)


def test_footprint_scores_average_the_landing_cells():
    scores = torch.arange(16, dtype=torch.float32)[None]  # a 4 x 4 grid, cell c scores c
    moving = cells_mask(0, 1)
    result = footprint_scores(scores, moving, (4, 4), radius=1)
    assert result[0, offset_index(1, 1, 1)].item() == (5 + 6) / 2  # cells 0, 1 land on 5, 6
    assert result[0, offset_index(1, -1, 1)].item() == (0 + 4) / 2  # cell 0 leaves the grid (0), cell 1 lands on 4
    assert footprint_scores(scores, cells_mask(), (4, 4), 1).abs().sum() == 0


@pytest.mark.parametrize("footprint", [False, True])
def test_the_destination_pointer_gives_the_same_offset_logits_through_the_kv_cache(footprint):
    from affordhub.policies.affordance.prior import KVCache

    config = replace(POINTER, move_footprint=footprint)
    torch.manual_seed(2)
    prior = AffordancePrior(config).eval()
    current, plan = stack_pairs(3, torch.Generator().manual_seed(3))
    with torch.no_grad():
        full = prior(torch.cat([current, plan[:, :3]], 1))[:, -1]
        cache = KVCache(config, 3, config.sequence_length, current.device, torch.float32)
        prior(current, cache)
        for slot in range(3):
            cached = prior(plan[:, slot : slot + 1], cache)[:, -1]
    torch.testing.assert_close(cached, full)
    assert torch.isfinite(full[:, : config.num_offsets]).all()


def test_a_pointer_move_policy_round_trips_and_says_so_in_its_card(tmp_path):
    config = AffordanceConfig(
        stage="prior", vq_local_codes=True, prior_plan_cells=4, prior_move_radius=3, prior_move_pointer=True
    )
    policy = AffordancePolicy(config).eval()
    assert policy.prior.config.move_pointer
    policy.save_pretrained(tmp_path)
    assert "a pointer at the cell it lands on" in (tmp_path / "README.md").read_text()
    loaded = AffordancePolicy.from_pretrained(tmp_path).eval()
    images = torch.rand(2, 3, 64, 64)
    torch.testing.assert_close(
        policy.sample_goals(images, 2, generator=torch.Generator().manual_seed(3)),
        loaded.sample_goals(images, 2, generator=torch.Generator().manual_seed(3)),
    )
    with pytest.raises(ValueError, match="prior_move_pointer needs a move goal"):
        AffordanceConfig(prior_move_pointer=True)
    with pytest.raises(ValueError, match="prior_move_pointer must be true or false"):
        AffordanceConfig(vq_local_codes=True, prior_plan_cells=4, prior_move_radius=3, prior_move_pointer="yes")
