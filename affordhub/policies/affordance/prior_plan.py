"""The prior's change plan and move goal, the parts of `AffordancePrior` (prior.py) that the paper does not have.

Optional change plan (`plan_cells` P > 0, off in the paper preset): P tokens between the two images name the cells
where the scene changes most, most-changed first, or "none" (token `num_codes`) once the change falls below a
threshold: [current ; plan ; goal]. Their targets come from the pixels of the training pair (`change_plan`); at
sampling the prior draws them first (with `plan_keeps_rest`, every cell the plan does not name then keeps its
current code). Without a plan, each goal cell decides on its own whether its object stays,
so a sample often erases an object here without placing it there, or places a copy while keeping the original;
with one, "which object moves, and where to" is decided once, up front, and every goal cell also sees whether
the plan names it. The plan head is a pointer over the current cells (`_plan_logits`).

Optional move goal (`move_radius` R > 0, with a plan; not in the paper): the goal is not drawn code by code at all.
The plan names the cells of one object in the current image, and one more token, predicted at the last plan
position, says by how many whole cells (dy, dx), each in [-R, R], that object moves (`move_offsets`); the goal
codes are then the current ones with the object's cells emptied and their codes written at the moved place
(`apply_move`). The object is the one the plan names first, grown to the whole object in code space
(`object_cells`), so a plan that names only part of an object still moves all of it, and one that strays onto a
second object does not move that one too. With cell-local codes (`vq_local_codes`) an
object's codes stay its codes wherever it is, so the goal shows the same object, in its colour, elsewhere, and
every other cell unchanged. Training targets come from
the pixels of the pair (`move_plan`): a goal in which one object moved rigidly, as in the simulator's pushes,
pick-and-places and stacks (not what a hand deforming a towel does). Sampling allows only offsets that keep the
named cells on the grid.

Optional destination pointer (`move_pointer`, with a move goal; not in the paper): the offset's logits also get a
pointer term, the scaled dot product of a query at the last plan position with a key of the current cell where the
offset would put the object's first named cell (`first_object_cell`). A plain offset head has to compute "the other
object is 3 cells down and 5 left" from one vector, and a small prior barely learns it (its held-out offset bits stay
near a uniform draw's); a pointer reads "put it on that object" where that object is, as the plan's pointer does for
"move this one", so stacks become goals the prior can draw.

Optional footprint (`move_footprint`, with the pointer): an offset's pointer term is the mean of the query's
scores over every cell the moved object would cover (`footprint_scores`), not over its first named cell's landing
cell alone. Which of an object's cells the plan names first varies, so one cell's landing place says only roughly
where the object lands (a cell or two off puts it next to the other object, not on it); the footprint's mean is
highest where the whole object covers the cells that score high, e.g. the cells of the object it is stacked on.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import torch
import torch.nn.functional as F
from torch import nn

from .sampling import sample_from_logits

if TYPE_CHECKING:
    from .prior import KVCache, PriorConfig

OBJECT_COLOR_DISTANCE = 0.12  # a pixel is part of an object when a channel differs this much from the table
SAME_OBJECT_COLOR_DISTANCE = 0.2  # a goal pixel shows the moved object when its colour is this close to it


class PlanAndMove:
    """The change plan's, the move goal's and the destination pointer's layers and steps, mixed into
    `AffordancePrior` (so their layers keep their names in its state dict). Each method is called by the prior's
    own `forward`, `sample` or `losses` only when its config asks for that part."""

    config: PriorConfig

    def _add_plan_layers(self) -> None:
        """The plan's, the move's and the pointer's layers (registered after the copy path's, before the blocks)."""
        config = self.config
        if config.plan_cells:
            self.plan_embedding = nn.Embedding(config.num_codes + 1, config.n_embd)  # the cell named, or none
            self.plan_slot_embedding = nn.Embedding(config.plan_cells, config.n_embd)
            self.planned_embedding = nn.Embedding(2, config.n_embd)  # does the plan name the goal cell predicted?
            # the plan head points at current cells: query (the position predicting a plan slot) . key (a cell)
            self.plan_query = nn.Linear(config.n_embd, config.n_embd)
            self.plan_key = nn.Linear(config.n_embd, config.n_embd)
            self.plan_none = nn.Linear(config.n_embd, 1)  # the logit of "no further change"
        if config.move_radius:
            self.offset_head = nn.Linear(config.n_embd, config.num_offsets)  # where the planned cells move
        if config.move_pointer:  # query (the position predicting the offset) . key (the destination cell)
            self.destination_query = nn.Linear(config.n_embd, config.n_embd)
            self.destination_key = nn.Linear(config.n_embd, config.n_embd)

    def _embed_plan(
        self, x: torch.Tensor, tokens: torch.Tensor, positions: torch.Tensor, sequence: torch.Tensor
    ) -> torch.Tensor:
        """`x` with the input vector of each plan token replaced: the cell it names (its plan embedding, position
        and current code) + its slot."""
        n, p = self.config.num_codes, self.config.plan_cells
        is_plan = (positions >= n) & (positions < n + p)
        if not is_plan.any():
            return x
        named = tokens.masked_fill(~is_plan, n)  # the cell each plan token names (none elsewhere)
        real = (named < n).unsqueeze(-1)
        cell = named.clamp(max=n - 1)
        current_code = sequence[:, :n].gather(1, cell)  # plan tokens come after every current code
        plan = (
            self.plan_embedding(named)
            + self.plan_slot_embedding((positions - n).clamp(0, p - 1))
            + self.segment_embedding.weight[2]
            + real * (self.position_embedding(cell) + self.token_embedding(current_code))
        )
        return torch.where(is_plan[:, None], plan, x)

    def _planned_hints(self, sequence: torch.Tensor, goal_cells: torch.Tensor) -> torch.Tensor:
        """(B, t_goal, E): the embedding of whether the plan names each predicted goal cell."""
        n, p = self.config.num_codes, self.config.plan_cells
        planned = (sequence[:, n : n + p, None] == goal_cells).any(1)  # (B, t_goal)
        return self.planned_embedding(planned.long())

    def _plan_and_move_logits(
        self,
        logits: torch.Tensor,
        hidden: torch.Tensor,
        h: torch.Tensor,
        positions: torch.Tensor,
        sequence: torch.Tensor,
        cache: KVCache | None,
    ) -> torch.Tensor:
        """`logits` (B, T', width) of the positions before the goal codes (`hidden`, the first T' of `h`) with the
        plan head's at the positions that predict a plan slot and, for a move, the offset's at the last plan one."""
        n, p = self.config.num_codes, self.config.plan_cells
        predicts_plan = (positions >= n - 1) & (positions < n + p - 1)
        plan_logits = self._pad(self._plan_logits(hidden, h, positions, cache))
        logits = torch.where(predicts_plan[: hidden.shape[1], None], plan_logits, logits)
        if not self.config.move_radius:
            return logits
        predicts_offset = (positions == n + p - 1)[:, None]
        offset_logits = self.offset_head(hidden).float()
        if self.config.move_pointer:
            offset_logits = offset_logits + self._destination_logits(hidden, h, positions, sequence, cache)
        return torch.where(predicts_offset, self._pad(offset_logits), logits)

    def _plan_logits(
        self, queries: torch.Tensor, h: torch.Tensor, positions: torch.Tensor, cache: KVCache | None
    ) -> torch.Tensor:
        """Plan logits (B, T, num_codes + 1) at `queries`: a pointer over the current cells, then "none".

        A cell's logit is the scaled dot product of the query with that cell's key, computed from the current
        image's own output at the cell, so "is there something to move here" is read where the cell is, not
        decoded from one vector. Keys of the current cells in `h` (at `positions`) are kept in the cache.
        """
        n = self.config.num_codes
        is_cell = positions < n
        if cache is not None:
            if is_cell.any():
                cache.cell_keys[:, positions[is_cell]] = self.plan_key(h[:, is_cell]).to(cache.cell_keys.dtype)
            keys = cache.cell_keys
        else:  # without a cache, every current cell is in this call
            keys = self.plan_key(h[:, :n])
        cells = self.plan_query(queries).float() @ keys.float().transpose(1, 2) / math.sqrt(queries.shape[-1])
        return torch.cat([cells, self.plan_none(queries).float()], -1)

    def _destination_logits(
        self,
        queries: torch.Tensor,
        h: torch.Tensor,
        positions: torch.Tensor,
        sequence: torch.Tensor,
        cache: KVCache | None,
    ) -> torch.Tensor:
        """The destination pointer's share of the offset logits (B, T, num_offsets) at `queries`.

        For each offset, the scaled dot product of the query with the destination key of the cell where that offset
        puts the plan's first object cell (0 for an offset that leaves the grid, which sampling rules out anyway);
        with `move_footprint`, the mean of those products over every cell the moved object lands on
        (`footprint_scores`).
        Computed only at the position that predicts the offset (zeros at the others), where the whole plan is in
        `sequence`. Keys of the current cells in `h` (at `positions`) are kept in the cache.
        """
        n, p = self.config.num_codes, self.config.plan_cells
        is_cell = positions < n
        if cache is not None:
            if is_cell.any():
                keys = self.destination_key(h[:, is_cell]).to(cache.destination_keys.dtype)
                cache.destination_keys[:, positions[is_cell]] = keys
            keys = cache.destination_keys
        else:  # without a cache, every current cell is in this call
            keys = self.destination_key(h[:, :n])
        logits = queries.new_zeros(*queries.shape[:2], self.config.num_offsets, dtype=torch.float32)
        row = (positions[: queries.shape[1]] == n + p - 1).nonzero().flatten()  # the offset's position, if here
        if not len(row):
            return logits
        query = self.destination_query(queries[:, row]).float()  # (B, 1, E)
        cells = query @ keys.float().transpose(1, 2) / math.sqrt(queries.shape[-1])  # (B, 1, num_codes)
        if self.config.move_footprint:
            moving = object_cells(sequence[:, :n], sequence[:, n : n + p], self.config.grid)
            logits[:, row] = footprint_scores(cells[:, 0], moving, self.config.grid, self.config.move_radius)[:, None]
            return logits
        h_grid, w_grid = self.config.grid
        anchor = first_object_cell(sequence[:, :n], sequence[:, n : n + p], self.config.grid)  # (B,)
        dy, dx = move_offsets(self.config.move_radius).to(anchor.device).unbind(-1)  # (O,)
        y, x = (anchor // w_grid)[:, None] + dy, (anchor % w_grid)[:, None] + dx  # (B, O)
        inside = (y >= 0) & (y < h_grid) & (x >= 0) & (x < w_grid)
        destination = (y.clamp(0, h_grid - 1) * w_grid + x.clamp(0, w_grid - 1))[:, None]  # (B, 1, O)
        logits[:, row] = cells.gather(2, destination).masked_fill(~inside[:, None], 0.0)
        return logits

    def _sample_plan(
        self,
        logits: torch.Tensor,
        cache: KVCache,
        temperature: float,
        generator: torch.Generator | list[torch.Generator] | None,
        copy_bias: float,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Draw the plan (B, P) from the logits (B, width) after the current codes, feeding each cell to the cache;
        returns it with the logits after it (distinct cells; only "none" after a "none")."""
        p = self.config.plan_cells
        plan = torch.empty(logits.shape[0], p, dtype=torch.long, device=logits.device)
        for slot in range(p):
            plan[:, slot] = sample_from_logits(
                self._plan_constraints(logits, plan[:, :slot]), temperature, None, None, generator
            )
            logits = self(plan[:, slot : slot + 1], cache, copy_bias)[:, -1]
        return plan, logits

    def _sample_move(
        self,
        current_codes: torch.Tensor,
        plan: torch.Tensor,
        logits: torch.Tensor,
        temperature: float,
        generator: torch.Generator | list[torch.Generator] | None,
    ) -> torch.Tensor:
        """The goal codes (B, h * w) of a move: the offset drawn from the logits after the plan, among those that
        keep the object on the grid, applied to the object the plan names (`object_cells`, `apply_move`)."""
        moving = object_cells(current_codes, plan, self.config.grid)
        logits = logits.masked_fill(~self._offsets_inside(moving), float("-inf"))
        offset = sample_from_logits(logits, temperature, None, None, generator)
        return apply_move(current_codes, moving, offset, self.config.grid, self.config.move_radius)

    def _cells_the_plan_leaves(self, plan: torch.Tensor) -> torch.Tensor:
        """(B, h * w) bool: the cells the plan (B, P) does not name, which keep their current code."""
        cells = torch.arange(self.config.num_codes, device=plan.device)
        return ~(plan[:, :, None] == cells).any(1)

    def _move_losses(self, current_codes: torch.Tensor, plan: torch.Tensor | None) -> tuple[torch.Tensor, torch.Tensor]:
        """Mean cross-entropy (nats) of a move's offset given its cells, and of the cells; `plan` (B, P + 1)."""
        n, p = self.config.num_codes, self.config.plan_cells
        if plan is None or plan.shape != (current_codes.shape[0], p + 1):
            raise ValueError(f"this prior moves {p} cells: pass move tokens of shape (B, {p + 1})")
        logits = self(torch.cat([current_codes, plan[:, :p]], dim=1))[:, n - 1 :].float()
        plan_loss = F.cross_entropy(logits[:, :p].reshape(-1, logits.shape[-1]), plan[:, :p].reshape(-1))
        return F.cross_entropy(logits[:, p], plan[:, p]), plan_loss

    def _offsets_inside(self, moving: torch.Tensor) -> torch.Tensor:
        """(B, logits_width) bool: the offsets that keep every cell of `moving` (B, h * w) bool on the grid."""
        h, w = self.config.grid
        cells = torch.arange(h * w, device=moving.device)
        y, x = (cells // w)[None, :, None], (cells % w)[None, :, None]  # (1, n, 1)
        dy, dx = move_offsets(self.config.move_radius).to(moving.device).unbind(-1)  # (O,)
        inside = ((y + dy >= 0) & (y + dy < h) & (x + dx >= 0) & (x + dx < w)) | ~moving[:, :, None]
        return F.pad(inside.all(1), (0, self.logits_width - self.config.num_offsets), value=False)

    def _plan_constraints(self, logits: torch.Tensor, chosen: torch.Tensor) -> torch.Tensor:
        """Plan logits (B, width) with the cells already chosen ruled out, and only "none" left after a "none"."""
        if not chosen.shape[1]:
            return logits
        none = self.config.none_cell
        logits = logits.scatter(1, chosen, float("-inf"))
        only_none = torch.full_like(logits, float("-inf"))
        only_none[:, none] = 0.0
        return torch.where((chosen == none).any(1, keepdim=True), only_none, logits)


def change_plan(
    current_images: torch.Tensor, goal_images: torch.Tensor, grid: tuple[int, int], cells: int, threshold: float
) -> torch.Tensor:
    """The plan tokens of (current, goal) image pairs: (B, 3, H, W) x 2 -> (B, cells).

    A cell's change is the mean absolute pixel difference over its patch of the image (the code grid `grid` laid
    over the pixels); the plan names the `cells` most-changed cells, most-changed first, and "none" (index h * w)
    for every slot whose change is below `threshold`.
    """
    h, w = grid
    change = F.adaptive_avg_pool2d((goal_images.float() - current_images.float()).abs().mean(1, keepdim=True), (h, w))
    scores, order = change.flatten(1).topk(cells, dim=1)
    return order.masked_fill(scores < threshold, h * w)


# ------------------------------------------------------------------ the move goal (`move_radius` R > 0)
def move_offsets(radius: int) -> torch.Tensor:
    """The (dy, dx) cell offsets a move can take, (2R+1)^2 x 2 int64, row-major: index (dy + R) * (2R+1) + dx + R."""
    steps = torch.arange(-radius, radius + 1)
    return torch.cartesian_prod(steps, steps)


def move_plan(
    current_images: torch.Tensor, goal_images: torch.Tensor, grid: tuple[int, int], cells: int, radius: int
) -> torch.Tensor:
    """The move targets of (current, goal) image pairs: (B, 3, H, W) x 2 -> (B, cells + 1) int64.

    One object is taken to have moved whole: the one whose pixels in the current image changed most. Its tokens
    are the cells its pixels cover in the current image, most-covered first, "none" (index h * w) after them,
    then the index of its displacement in whole cells (`move_offsets`), clipped to `radius`. The table colour
    is each image's median colour; an object pixel differs from it by `OBJECT_COLOR_DISTANCE` in some channel.
    The displacement is the one between the object's pixels in the two images (in the goal: the component of
    its colour that overlaps where the scene changed). A pair with no such object gives no cells and offset 0.
    """
    import cv2
    import numpy as np

    h, w = grid
    side = 2 * radius + 1
    none = h * w
    current = current_images.detach().float().cpu().permute(0, 2, 3, 1).numpy()
    goal = goal_images.detach().float().cpu().permute(0, 2, 3, 1).numpy()
    rows = []
    for c, g in zip(current, goal):
        cell_h, cell_w = c.shape[0] / h, c.shape[1] / w
        tokens = [none] * cells + [radius * side + radius]
        object_c = np.abs(c - np.median(c.reshape(-1, 3), 0)).max(-1) > OBJECT_COLOR_DISTANCE
        object_g = np.abs(g - np.median(g.reshape(-1, 3), 0)).max(-1) > OBJECT_COLOR_DISTANCE
        changed = np.abs(g - c).max(-1) > OBJECT_COLOR_DISTANCE
        left = changed & object_c & ~object_g  # the object was here and is no longer
        count, labels = cv2.connectedComponents(object_c.astype(np.uint8), connectivity=8)
        overlap = np.bincount(labels[left], minlength=count)
        overlap[0] = 0
        if overlap.max() >= 2:
            footprint = labels == overlap.argmax()
            color = c[footprint].mean(0)
            same = object_g & (np.abs(g - color).max(-1) < SAME_OBJECT_COLOR_DISTANCE)
            count_g, labels_g = cv2.connectedComponents(same.astype(np.uint8), connectivity=8)
            arrived = np.bincount(labels_g[same & changed], minlength=count_g)
            arrived[0] = 0
            if arrived.max() >= 2:
                ys, xs = np.nonzero(footprint)
                yg, xg = np.nonzero(labels_g == arrived.argmax())
                dy = int(np.clip(np.rint((yg.mean() - ys.mean()) / cell_h), -radius, radius))
                dx = int(np.clip(np.rint((xg.mean() - xs.mean()) / cell_w), -radius, radius))
                covered = np.bincount((ys // cell_h).astype(int) * w + (xs // cell_w).astype(int), minlength=h * w)
                named = [int(i) for i in np.argsort(-covered, kind="stable") if covered[i] > 0][:cells]
                tokens = named + [none] * (cells - len(named)) + [(dy + radius) * side + dx + radius]
        rows.append(tokens)
    return torch.tensor(rows, dtype=torch.long, device=current_images.device)


def _named_object_cells(
    current_codes: torch.Tensor, plan: torch.Tensor, grid: tuple[int, int]
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """(objects (B, h * w): cells whose code is not the table's (the most frequent code), first (B,): the plan's
    first named cell that is not bare table (its first cell when every named cell is), any (B,): whether there is one)."""
    h, w = grid
    table = current_codes.mode(dim=1).values
    objects = current_codes != table[:, None]
    on_object = (plan < h * w) & objects.gather(1, plan.clamp(max=h * w - 1))
    first = plan.gather(1, on_object.int().argmax(1, keepdim=True)).squeeze(1).clamp(max=h * w - 1)
    return objects, first, on_object.any(1)


def first_object_cell(current_codes: torch.Tensor, plan: torch.Tensor, grid: tuple[int, int]) -> torch.Tensor:
    """The cell (B,) int64 that a move's plan (B, P) names first on an object (`object_cells` grows it to the
    object); its first cell (clamped to the grid) when it names none."""
    return _named_object_cells(current_codes, plan, grid)[1]


def object_cells(current_codes: torch.Tensor, plan: torch.Tensor, grid: tuple[int, int]) -> torch.Tensor:
    """The cells (B, h * w) bool of the one object that the plan (B, P) names first: its first named cell that is
    not bare table, grown to the 8-connected cells whose code is not the table's (the most frequent code of the
    current image). Named cells of bare table seed nothing, since moving them would only paint table over what lies
    at the destination; cells the plan names on other objects are left where they are, so a goal moves one object.

    With cell-local codes a cell shows table and nothing else exactly when it has the table's code, so this is the
    whole of the object, however many of its cells the plan named.
    """
    h, w = grid
    objects, first, any_object = _named_object_cells(current_codes, plan, grid)
    seed = torch.zeros(len(plan), h * w, device=plan.device).scatter_(1, first[:, None], 1.0)
    cells = (seed * any_object[:, None]).view(-1, 1, h, w)
    objects = objects.view(-1, 1, h, w).float()
    for _ in range(h * w):
        grown = torch.maximum(cells, F.max_pool2d(cells, 3, 1, 1) * objects)
        if torch.equal(grown, cells):
            break
        cells = grown
    return cells.view(-1, h * w) > 0


def landing_cells(grid: tuple[int, int], radius: int) -> torch.Tensor:
    """(h * w, O) int64: the cell where offset o (`move_offsets`) puts cell c, or h * w when it leaves the grid."""
    h, w = grid
    cells = torch.arange(h * w)
    dy, dx = move_offsets(radius).unbind(-1)
    y, x = (cells // w)[:, None] + dy, (cells % w)[:, None] + dx
    inside = (y >= 0) & (y < h) & (x >= 0) & (x < w)
    return torch.where(inside, y * w + x, h * w)


def footprint_scores(scores: torch.Tensor, moving: torch.Tensor, grid: tuple[int, int], radius: int) -> torch.Tensor:
    """(B, O): for each offset, the mean of the cell `scores` (B, h * w) over the cells where the offset puts the
    `moving` cells (B, h * w) bool; a cell moved off the grid scores 0, and no moving cell gives 0 everywhere."""
    landing = landing_cells(grid, radius).to(scores.device)
    padded = F.pad(scores.float(), (0, 1))  # the off-grid cell scores 0
    weights = moving.float() / moving.sum(1, keepdim=True).clamp(min=1)
    return torch.einsum("bn,bno->bo", weights, padded[:, landing])


def apply_move(
    current_codes: torch.Tensor, moving: torch.Tensor, offset: torch.Tensor, grid: tuple[int, int], radius: int
) -> torch.Tensor:
    """The goal codes (B, h * w) of moving the cells `moving` (B, h * w) bool by `offset` (B,) (`move_offsets`).

    The moving cells are first emptied (they get the most frequent code of the current image, its table) and
    then their current codes are written at the moved positions; cells moved off the grid are dropped.
    """
    h, w = grid
    table = current_codes.mode(dim=1).values
    goal = torch.where(moving, table[:, None], current_codes)
    dy, dx = move_offsets(radius).to(goal.device)[offset].unbind(-1)
    row, cell = torch.nonzero(moving, as_tuple=True)
    y, x = cell // w + dy[row], cell % w + dx[row]
    inside = (y >= 0) & (y < h) & (x >= 0) & (x < w)
    goal[row[inside], (y * w + x)[inside]] = current_codes[row[inside], cell[inside]]
    return goal
