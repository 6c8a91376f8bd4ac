"""Autoregressive prior p(z_goal | z_current): a decoder-only Transformer in the style of nanoGPT.

The sequence is [current codes ; goal codes], both in raster order (2 * h * w tokens). Each token gets a
token embedding, an embedding of its spatial position (shared by the two images, so "the same cell in the
current image" is easy to attend to) and a segment embedding (current or goal). The loss covers the goal codes
only. Sampling prefills the current codes once, then decodes the goal codes one at a time from a preallocated
key/value cache; `num_samples` goals per image are drawn as one batch.

Optional copy path (`copy_current`, off in the paper preset): most of a goal image is the current image, cell for
cell. With it, the input that predicts goal cell i also gets an embedding of the current code at cell i, and the
output distribution is a mixture, gated per cell, of the Transformer's distribution and a point mass on that current
code (a pointer-generator copy). The model then only has to learn where the scene changes and into what; without
it, a small prior trained on a few hundred scenes memorises their goal frames before it learns to keep the scene.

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
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from affordhub.utils.generators import per_image_generators

COPY_GATE_INIT = 2.0  # initial logit of the copy gate


@dataclass
class PriorConfig:
    vocab_size: int
    num_codes: int  # codes per image; the sequence is 2 * num_codes long
    n_layer: int
    n_head: int
    n_embd: int
    ffn_dim: int
    dropout: float = 0.0
    copy_current: bool = False  # the copy path of the module docstring
    plan_cells: int = 0  # the change plan of the module docstring: P tokens before the goal codes
    plan_keeps_rest: bool = False  # at sampling, cells the plan does not name keep their current code
    move_radius: int = 0  # the move goal of the module docstring: the plan's cells move by at most R cells
    move_pointer: bool = False  # the destination pointer of the module docstring

    @classmethod
    def from_affordance_config(cls, config) -> PriorConfig:
        """The prior's part of an `AffordanceConfig`."""
        return cls(
            config.codebook_size,
            config.num_codes,
            config.prior_n_layer,
            config.prior_n_head,
            config.prior_n_embd,
            config.prior_ffn_dim,
            config.prior_dropout,
            config.prior_copy_current and not config.prior_move_radius,  # a move has no goal codes to copy
            config.prior_plan_cells,
            config.prior_plan_keeps_rest,
            config.prior_move_radius,
            config.prior_move_pointer,  # AffordanceConfig refuses it without a move goal
        )

    @property
    def none_cell(self) -> int:
        """The plan token that says "no further change"."""
        return self.num_codes

    @property
    def sequence_length(self) -> int:
        """[current ; plan ; goal], or [current ; plan] for a move (the last plan position predicts the offset)."""
        if self.move_radius:
            return self.num_codes + self.plan_cells
        return 2 * self.num_codes + self.plan_cells

    @property
    def decoding_steps(self) -> int:
        """Tokens drawn per goal: the plan, then the move's offset or every goal code."""
        return self.plan_cells + (1 if self.move_radius else self.num_codes)

    @property
    def grid(self) -> tuple[int, int]:
        """The code grid (h, w): square."""
        side = math.isqrt(self.num_codes)
        return side, side

    @property
    def num_offsets(self) -> int:
        """The moves a move goal can take, (2R+1)^2 (`move_offsets`)."""
        return (2 * self.move_radius + 1) ** 2


class KVCache:
    """Preallocated keys/values for every layer: (n_layer, 2, B, n_head, max_len, head_dim).

    It also keeps the tokens fed so far (B, max_len), which the copy path reads the current codes from.
    """

    def __init__(self, config: PriorConfig, batch_size: int, max_len: int, device, dtype):
        head_dim = config.n_embd // config.n_head
        self.data = torch.empty(
            config.n_layer, 2, batch_size, config.n_head, max_len, head_dim, device=device, dtype=dtype
        )
        self.tokens = torch.empty(batch_size, max_len, dtype=torch.long, device=device)
        # with the change plan: the pointer keys of the current cells (`AffordancePrior._plan_logits`)
        self.cell_keys = (
            torch.empty(batch_size, config.num_codes, config.n_embd, device=device, dtype=dtype)
            if config.plan_cells
            else None
        )
        # with the destination pointer: its keys of the current cells (`AffordancePrior._destination_logits`)
        self.destination_keys = (
            torch.empty(batch_size, config.num_codes, config.n_embd, device=device, dtype=dtype)
            if config.move_pointer
            else None
        )
        self.length = 0  # number of positions filled so far

    def nbytes(self) -> int:
        """Memory held by the cache."""
        tensors = [self.data, self.tokens, self.cell_keys, self.destination_keys]
        tensors = [t for t in tensors if t is not None]
        return sum(t.numel() * t.element_size() for t in tensors)


class CausalSelfAttention(nn.Module):
    def __init__(self, config: PriorConfig):
        super().__init__()
        self.n_head = config.n_head
        self.qkv = nn.Linear(config.n_embd, 3 * config.n_embd)
        self.proj = nn.Linear(config.n_embd, config.n_embd)
        self.dropout = config.dropout
        self.resid_dropout = nn.Dropout(config.dropout)

    def forward(self, x: torch.Tensor, cache: torch.Tensor | None = None, start: int = 0) -> torch.Tensor:
        """Self-attention of x (B, T, C) at positions start..start+T-1.

        With `cache` (this layer's (2, B, H, max_len, hd) slice), keys/values are written at those positions and
        queries attend to everything up to them; without it, plain causal attention over x.
        """
        b, t, c = x.shape
        q, k, v = self.qkv(x).split(c, dim=2)
        q, k, v = (z.view(b, t, self.n_head, c // self.n_head).transpose(1, 2) for z in (q, k, v))
        dropout = self.dropout if self.training else 0.0
        if cache is None:
            y = F.scaled_dot_product_attention(q, k, v, dropout_p=dropout, is_causal=True)
        else:
            end = start + t
            cache[0, :, :, start:end] = k
            cache[1, :, :, start:end] = v
            if start == 0:  # prefill: plain causal attention over the new tokens
                y = F.scaled_dot_product_attention(q, k, v, is_causal=True)
            elif t == 1:  # one decoding step attends to everything cached so far
                y = F.scaled_dot_product_attention(q, cache[0, :, :, :end], cache[1, :, :, :end])
            else:
                # queries at start..end-1 see keys 0..their own position
                mask = torch.ones(t, end, dtype=torch.bool, device=x.device).tril(diagonal=start)
                y = F.scaled_dot_product_attention(q, cache[0, :, :, :end], cache[1, :, :, :end], attn_mask=mask)
        y = y.transpose(1, 2).contiguous().view(b, t, c)
        return self.resid_dropout(self.proj(y))


class MLP(nn.Module):
    def __init__(self, config: PriorConfig):
        super().__init__()
        self.fc = nn.Linear(config.n_embd, config.ffn_dim)
        self.proj = nn.Linear(config.ffn_dim, config.n_embd)
        self.dropout = nn.Dropout(config.dropout)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.dropout(self.proj(F.gelu(self.fc(x))))


class Block(nn.Module):
    """Pre-LayerNorm Transformer block."""

    def __init__(self, config: PriorConfig):
        super().__init__()
        self.ln_1 = nn.LayerNorm(config.n_embd)
        self.attn = CausalSelfAttention(config)
        self.ln_2 = nn.LayerNorm(config.n_embd)
        self.mlp = MLP(config)

    def forward(self, x: torch.Tensor, cache: torch.Tensor | None = None, start: int = 0) -> torch.Tensor:
        x = x + self.attn(self.ln_1(x), cache, start)
        return x + self.mlp(self.ln_2(x))


class AffordancePrior(nn.Module):
    """Decoder-only Transformer over [current codes ; plan ; goal codes]."""

    def __init__(self, config: PriorConfig):
        super().__init__()
        self.config = config
        plan = config.plan_cells > 0
        self.token_embedding = nn.Embedding(config.vocab_size, config.n_embd)
        self.position_embedding = nn.Embedding(config.num_codes, config.n_embd)
        self.segment_embedding = nn.Embedding(3 if plan else 2, config.n_embd)  # current, goal(, plan)
        if config.copy_current:
            self.aligned_embedding = nn.Embedding(
                config.vocab_size, config.n_embd
            )  # current code of the cell predicted
            self.copy_gate = nn.Linear(config.n_embd, 1)  # logit of "copy the current code" per goal cell
        if plan:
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
        self.drop = nn.Dropout(config.dropout)
        self.blocks = nn.ModuleList([Block(config) for _ in range(config.n_layer)])
        self.ln_f = nn.LayerNorm(config.n_embd)
        self.head = nn.Linear(config.n_embd, config.vocab_size, bias=False)
        self.apply(self._init_weights)
        for name, parameter in self.named_parameters():
            if name.endswith("proj.weight"):  # GPT-2 scaled init of residual projections
                nn.init.normal_(parameter, mean=0.0, std=0.02 / math.sqrt(2 * config.n_layer))
        if config.copy_current:  # start out copying (gate ~0.88): a goal looks like its scene far more than not
            nn.init.constant_(self.copy_gate.bias, COPY_GATE_INIT)

    @staticmethod
    def _init_weights(module: nn.Module) -> None:
        if isinstance(module, (nn.Linear, nn.Embedding)):
            nn.init.normal_(module.weight, mean=0.0, std=0.02)
            if isinstance(module, nn.Linear) and module.bias is not None:
                nn.init.zeros_(module.bias)

    @property
    def sequence_length(self) -> int:
        return self.config.sequence_length

    @property
    def logits_width(self) -> int:
        """Width of `forward`'s logits: the codebook, or the plan's cells + none when that is wider."""
        plan_width = self.config.num_codes + 1 if self.config.plan_cells else 0
        offset_width = self.config.num_offsets if self.config.move_radius else 0
        return max(self.config.vocab_size, plan_width, offset_width)

    def forward(self, tokens: torch.Tensor, cache: KVCache | None = None, copy_bias: float = 0.0) -> torch.Tensor:
        """Logits (B, T, width) for the next token after each of `tokens` (B, T) of the [current ; plan ; goal] sequence.

        Plan tokens are cell indices (or `none_cell`); the logits that predict them are the plan head's, those that
        predict goal codes the codebook's, each padded with -inf to `logits_width`. With a cache, `tokens` continue the
        sequence at position `cache.length` and the cache advances. With the copy path the goal logits are
        normalised log-probabilities (softmax, sampling and cross-entropy are unchanged); `copy_bias` is added to
        the copy gate's logit (a sampling-time knob: < 0 copies less, > 0 more).
        """
        start = cache.length if cache is not None else 0
        t = tokens.shape[1]
        if start + t > self.sequence_length:
            raise ValueError(f"sequence of {start + t} tokens exceeds the prior's {self.sequence_length}")
        sequence = tokens
        if cache is not None:
            cache.tokens[:, start : start + t] = tokens
            sequence = cache.tokens[:, : start + t]
        n, p = self.config.num_codes, self.config.plan_cells
        positions = torch.arange(start, start + t, device=tokens.device)
        x = self._embed(tokens, positions, sequence)
        # position j predicts token j + 1: a plan slot for n - 1 <= j < n + p - 1, then goal cell j + 1 - n - p
        # (or, for a move, the offset at j = n + p - 1)
        predicts_plan = (positions >= n - 1) & (positions < n + p - 1)
        move = self.config.move_radius > 0
        goal_cells = positions[positions >= n + p - 1] + 1 - n - p if not move else positions[:0]
        predicts_goal = slice(t - len(goal_cells), t)
        if len(goal_cells):
            hints = 0
            if self.config.copy_current:
                current = sequence[:, goal_cells]  # the current code of each predicted goal cell (B, t_goal)
                hints = hints + self.aligned_embedding(current)
            if p:
                planned = (sequence[:, n : n + p, None] == goal_cells).any(1)  # (B, t_goal)
                hints = hints + self.planned_embedding(planned.long())
            x = torch.cat([x[:, : predicts_goal.start], x[:, predicts_goal] + hints], 1)
        x = self.drop(x)
        for layer, block in enumerate(self.blocks):
            x = block(x, cache.data[layer] if cache is not None else None, start)
        if cache is not None:
            cache.length = start + t
        h = self.ln_f(x)
        goal_logits = self.head(h[:, predicts_goal]).float()
        if self.config.copy_current and len(goal_cells):
            goal_logits = self._mix_copy(goal_logits, h[:, predicts_goal], current, copy_bias)
        other = h[:, : predicts_goal.start]  # positions that predict a current code or a plan token
        other_logits = self._pad(self.head(other).float())
        if p:
            plan_logits = self._pad(self._plan_logits(other, h, positions, cache))
            other_logits = torch.where(predicts_plan[: predicts_goal.start, None], plan_logits, other_logits)
        if move:
            predicts_offset = (positions == n + p - 1)[:, None]
            offset_logits = self.offset_head(other).float()
            if self.config.move_pointer:
                offset_logits = offset_logits + self._destination_logits(other, h, positions, sequence, cache)
            other_logits = torch.where(predicts_offset, self._pad(offset_logits), other_logits)
        return torch.cat([other_logits, self._pad(goal_logits)], 1)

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
        puts the plan's first object cell (0 for an offset that leaves the grid, which sampling rules out anyway).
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
        h_grid, w_grid = self.config.grid
        anchor = first_object_cell(sequence[:, :n], sequence[:, n : n + p], self.config.grid)  # (B,)
        dy, dx = move_offsets(self.config.move_radius).to(anchor.device).unbind(-1)  # (O,)
        y, x = (anchor // w_grid)[:, None] + dy, (anchor % w_grid)[:, None] + dx  # (B, O)
        inside = (y >= 0) & (y < h_grid) & (x >= 0) & (x < w_grid)
        destination = (y.clamp(0, h_grid - 1) * w_grid + x.clamp(0, w_grid - 1))[:, None]  # (B, 1, O)
        logits[:, row] = cells.gather(2, destination).masked_fill(~inside[:, None], 0.0)
        return logits

    def _embed(self, tokens: torch.Tensor, positions: torch.Tensor, sequence: torch.Tensor) -> torch.Tensor:
        """Input vectors of `tokens` at `positions`: token + cell position + segment, or, for a plan token, the cell
        it names (its plan embedding, position and current code) + its slot."""
        n, p = self.config.num_codes, self.config.plan_cells
        is_plan = (positions >= n) & (positions < n + p)
        is_goal = positions >= n + p
        cells = torch.where(is_goal, positions - n - p, positions).clamp(max=n - 1)
        codes = tokens.masked_fill(is_plan, 0)
        x = self.token_embedding(codes) + self.position_embedding(cells) + self.segment_embedding(is_goal.long())
        if not p or not is_plan.any():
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

    def _pad(self, logits: torch.Tensor) -> torch.Tensor:
        """Right-pad the last dimension with -inf to `logits_width`."""
        missing = self.logits_width - logits.shape[-1]
        return F.pad(logits, (0, missing), value=float("-inf")) if missing else logits

    def _mix_copy(
        self, logits: torch.Tensor, hidden: torch.Tensor, current: torch.Tensor, copy_bias: float = 0.0
    ) -> torch.Tensor:
        """log((1 - g) softmax(logits) + g onehot(current)), g = sigmoid(copy_gate(hidden) + copy_bias), in float32."""
        gate = self.copy_gate(hidden).float() + copy_bias  # (B, T, 1)
        log_probs = torch.log_softmax(logits.float(), -1) + F.logsigmoid(-gate)
        index = current.unsqueeze(-1)
        copied = torch.logaddexp(log_probs.gather(-1, index), F.logsigmoid(gate))
        return log_probs.scatter(-1, index, copied)

    def losses(
        self, current_codes: torch.Tensor, goal_codes: torch.Tensor, plan: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor | None]:
        """Mean cross-entropy (nats) of the goal codes given the current codes (and plan), and of the plan tokens.

        `current_codes`, `goal_codes`: (B, num_codes); `plan` (B, plan_cells), needed with the change plan
        (`change_plan`). The plan's loss is None without one. For a move goal, `plan` is (B, plan_cells + 1), the
        cells then the offset (`move_plan`); the first loss is then the offset's (the goal given the plan), and the
        goal codes are not needed.
        """
        n, p = self.config.num_codes, self.config.plan_cells
        if self.config.move_radius:
            if plan is None or plan.shape != (current_codes.shape[0], p + 1):
                raise ValueError(f"this prior moves {p} cells: pass move tokens of shape (B, {p + 1})")
            logits = self(torch.cat([current_codes, plan[:, :p]], dim=1))[:, n - 1 :].float()
            plan_loss = F.cross_entropy(logits[:, :p].reshape(-1, logits.shape[-1]), plan[:, :p].reshape(-1))
            return F.cross_entropy(logits[:, p], plan[:, p]), plan_loss
        if p and (plan is None or plan.shape != (current_codes.shape[0], p)):
            raise ValueError(f"this prior plans {p} cells: pass plan tokens of shape (B, {p})")
        parts = [current_codes, plan, goal_codes] if p else [current_codes, goal_codes]
        logits = self(torch.cat(parts, dim=1)[:, :-1])[:, n - 1 :].float()
        goal_logits = logits[:, p:]
        goal_loss = F.cross_entropy(goal_logits.reshape(-1, logits.shape[-1]), goal_codes.reshape(-1))
        if not p:
            return goal_loss, None
        return goal_loss, F.cross_entropy(logits[:, :p].reshape(-1, logits.shape[-1]), plan.reshape(-1))

    def loss(
        self, current_codes: torch.Tensor, goal_codes: torch.Tensor, plan: torch.Tensor | None = None
    ) -> torch.Tensor:
        """Training loss, nats per goal code (`combined_loss` of `losses`)."""
        return self.combined_loss(*self.losses(current_codes, goal_codes, plan))

    def combined_loss(self, goal_loss: torch.Tensor, plan_loss: torch.Tensor | None) -> torch.Tensor:
        """NLL of the goal codes plus the plan's NLL spread over the goal codes: the joint NLL per goal code (for a
        move goal: the joint NLL of the plan and the offset, per pair)."""
        if plan_loss is None:
            return goal_loss
        if self.config.move_radius:
            return goal_loss + plan_loss * self.config.plan_cells
        return goal_loss + plan_loss * self.config.plan_cells / self.config.num_codes

    @torch.no_grad()
    def sample(
        self,
        current_codes: torch.Tensor,
        num_samples: int = 1,
        temperature: float = 1.0,
        top_k: int | None = None,
        top_p: float | None = None,
        generator: torch.Generator | Sequence[torch.Generator] | None = None,
        copy_bias: float = 0.0,
    ) -> torch.Tensor:
        """Sample `num_samples` goal code sequences per row of `current_codes` (B, num_codes) -> (B, N, num_codes).

        Rows are expanded to B * N sequences that share one prefill-and-decode pass over a preallocated cache; with
        the change plan, each draws its plan first (distinct cells; "none" ends it), at the same temperature.
        `generator`: one generator for the batch, or B generators, one per row (`affordhub.utils.generators`):
        row i's samples then draw from generator i only. `copy_bias` shifts the copy gate's logit (see `forward`);
        it needs the copy path. With a move goal, the plan then the offset are drawn and the goal is `apply_move`.
        """
        if copy_bias and not self.config.copy_current:
            raise ValueError("copy_bias needs a prior with the copy path (prior_copy_current)")
        b, n, p = current_codes.shape[0], self.config.num_codes, self.config.plan_cells
        if current_codes.shape[1] != n:
            raise ValueError(f"expected {n} current codes per image, got {current_codes.shape[1]}")
        generator = per_image_generators(generator, b) or generator
        prompt = current_codes.repeat_interleave(num_samples, dim=0)
        dtype = next(self.parameters()).dtype
        if torch.is_autocast_enabled(prompt.device.type):
            dtype = torch.get_autocast_dtype(prompt.device.type)
        fed = self.sequence_length - (0 if self.config.move_radius else 1)  # a move feeds its whole plan
        cache = KVCache(self.config, prompt.shape[0], fed, prompt.device, dtype)
        logits = self(prompt, cache, copy_bias)[:, -1]
        plan = torch.empty(prompt.shape[0], p, dtype=torch.long, device=prompt.device)
        for slot in range(p):
            plan[:, slot] = sample_from_logits(
                self._plan_constraints(logits, plan[:, :slot]), temperature, None, None, generator
            )
            logits = self(plan[:, slot : slot + 1], cache, copy_bias)[:, -1]
        if self.config.move_radius:
            moving = object_cells(prompt, plan, self.config.grid)
            logits = logits.masked_fill(~self._offsets_inside(moving), float("-inf"))
            offset = sample_from_logits(logits, temperature, None, None, generator)
            return apply_move(prompt, moving, offset, self.config.grid, self.config.move_radius).view(b, num_samples, n)
        keep = None
        if p and self.config.plan_keeps_rest:  # (B * N, n): cells outside the plan, which keep their current code
            keep = ~(plan[:, :, None] == torch.arange(n, device=plan.device)).any(1)
        goal = torch.empty(prompt.shape[0], n, dtype=torch.long, device=prompt.device)
        for i in range(n):
            goal[:, i] = sample_from_logits(logits, temperature, top_k, top_p, generator)
            if keep is not None:
                goal[:, i] = torch.where(keep[:, i], prompt[:, i], goal[:, i])
            if i + 1 < n:
                logits = self(goal[:, i : i + 1], cache, copy_bias)[:, -1]
        return goal.view(b, num_samples, n)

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


def sample_from_logits(
    logits: torch.Tensor,
    temperature: float = 1.0,
    top_k: int | None = None,
    top_p: float | None = None,
    generator: torch.Generator | list[torch.Generator] | None = None,
) -> torch.Tensor:
    """One token per row of `logits` (B, V): temperature, then optional top-k and nucleus (top-p) filtering.

    temperature 0 means greedy. `generator`: one generator for every row, or a list of G generators for G equal
    contiguous groups of rows (group g, e.g. the samples of image g, draws from generator g only). A generator on
    another device than the logits is honoured by sampling there.
    """
    logits = logits.float()
    if temperature == 0:
        return logits.argmax(-1)
    if temperature < 0:
        raise ValueError(f"temperature must be >= 0, got {temperature}")
    logits = logits / temperature
    if top_k is not None:
        if top_k < 1:
            raise ValueError(f"top_k must be >= 1, got {top_k}")
        kth = torch.topk(logits, min(top_k, logits.shape[-1]), dim=-1).values[:, -1:]
        logits = logits.masked_fill(logits < kth, float("-inf"))
    if top_p is not None:
        if not 0 < top_p <= 1:
            raise ValueError(f"top_p must be in (0, 1], got {top_p}")
        sorted_logits, order = torch.sort(logits, descending=True, dim=-1)
        cumulative = sorted_logits.softmax(-1).cumsum(-1)
        remove = cumulative - sorted_logits.softmax(-1) >= top_p  # keep the smallest set reaching top_p
        logits = logits.masked_fill(remove.scatter(1, order, remove), float("-inf"))
    probs = logits.softmax(-1)
    if isinstance(generator, list):
        if len(probs) % len(generator):
            raise ValueError(f"{len(probs)} rows cannot be split into {len(generator)} equal groups")
        groups = probs.view(len(generator), -1, probs.shape[-1])
        return torch.cat([_multinomial(group, g) for group, g in zip(groups, generator)])
    return _multinomial(probs, generator)


def _multinomial(probs: torch.Tensor, generator: torch.Generator | None) -> torch.Tensor:
    """One index per row of `probs` (B, V) drawn from `generator`, on the generator's device."""
    if generator is not None and generator.device != probs.device:
        return torch.multinomial(probs.to(generator.device), 1, generator=generator).squeeze(1).to(probs.device)
    return torch.multinomial(probs, 1, generator=generator).squeeze(1)


# ------------------------------------------------------------------ the move goal (`move_radius` R > 0)
OBJECT_COLOR_DISTANCE = 0.12  # a pixel is part of an object when a channel differs this much from the table
SAME_OBJECT_COLOR_DISTANCE = 0.2  # a goal pixel shows the moved object when its colour is this close to it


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
