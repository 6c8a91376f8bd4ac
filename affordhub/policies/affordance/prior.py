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

The change plan (`plan_cells`), the move goal (`move_radius`) and the destination pointer (`move_pointer`), none of
them in the paper preset, are in prior_plan.py (`PlanAndMove`): this file calls them where the sequence has a plan.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from affordhub.utils.generators import per_image_generators

from .prior_plan import PlanAndMove
from .sampling import sample_from_logits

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
    move_pointer: bool = False  # the destination pointer (prior_plan.py)
    move_footprint: bool = False  # the pointer scores the moved object's whole footprint (prior_plan.py)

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
            config.prior_move_footprint,  # and this one without the pointer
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
        # with the change plan: the pointer keys of the current cells (`PlanAndMove._plan_logits`)
        self.cell_keys = (
            torch.empty(batch_size, config.num_codes, config.n_embd, device=device, dtype=dtype)
            if config.plan_cells
            else None
        )
        # with the destination pointer: its keys of the current cells (`PlanAndMove._destination_logits`)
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


class AffordancePrior(PlanAndMove, nn.Module):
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
        self._add_plan_layers()  # prior_plan.py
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
        # (or, for a move, the offset at j = n + p - 1, and no goal cell)
        # (positions run start..start+t-1, so the goal-predicting ones are a suffix, found without a device sync)
        first_goal = t if self.config.move_radius else min(t, max(0, n + p - 1 - start))
        predicts_goal = slice(first_goal, t)
        goal_cells = torch.arange(start + first_goal + 1 - n - p, start + t + 1 - n - p, device=tokens.device)
        if len(goal_cells) and (self.config.copy_current or p):
            hints = 0
            if self.config.copy_current:
                current = sequence[:, goal_cells]  # the current code of each predicted goal cell (B, t_goal)
                hints = hints + self.aligned_embedding(current)
            if p:
                hints = hints + self._planned_hints(sequence, goal_cells)
            if predicts_goal.start:
                x = torch.cat([x[:, : predicts_goal.start], x[:, predicts_goal] + hints], 1)
            else:
                x = x + hints
        x = self.drop(x)
        for layer, block in enumerate(self.blocks):
            x = block(x, cache.data[layer] if cache is not None else None, start)
        if cache is not None:
            cache.length = start + t
        h = self.ln_f(x)
        goal_logits = self.head(h[:, predicts_goal]).float()
        if self.config.copy_current and len(goal_cells):
            goal_logits = self._mix_copy(goal_logits, h[:, predicts_goal], current, copy_bias)
        if predicts_goal.start == 0:  # every position predicts a goal code: each decoding step of the goal
            return self._pad(goal_logits)
        other = h[:, : predicts_goal.start]  # positions that predict a current code or a plan token
        other_logits = self._pad(self.head(other).float())
        if p:
            other_logits = self._plan_and_move_logits(other_logits, other, h, positions, sequence, cache)
        return torch.cat([other_logits, self._pad(goal_logits)], 1)

    def _embed(self, tokens: torch.Tensor, positions: torch.Tensor, sequence: torch.Tensor) -> torch.Tensor:
        """Input vectors of `tokens` at `positions`: token + cell position + segment, or, for a plan token, the cell
        it names and its slot (`_embed_plan`)."""
        n, p = self.config.num_codes, self.config.plan_cells
        is_plan = (positions >= n) & (positions < n + p)
        is_goal = positions >= n + p
        cells = torch.where(is_goal, positions - n - p, positions).clamp(max=n - 1)
        codes = tokens.masked_fill(is_plan, 0)
        x = self.token_embedding(codes) + self.position_embedding(cells) + self.segment_embedding(is_goal.long())
        return self._embed_plan(x, tokens, positions, sequence) if p else x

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
            return self._move_losses(current_codes, plan)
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
        keep = None
        if p:
            plan, logits = self._sample_plan(logits, cache, temperature, generator, copy_bias)
            if self.config.move_radius:
                return self._sample_move(prompt, plan, logits, temperature, generator).view(b, num_samples, n)
            if self.config.plan_keeps_rest:
                keep = self._cells_the_plan_leaves(plan)
        goal = torch.empty(prompt.shape[0], n, dtype=torch.long, device=prompt.device)
        for i in range(n):
            goal[:, i] = sample_from_logits(logits, temperature, top_k, top_p, generator)
            if keep is not None:
                goal[:, i] = torch.where(keep[:, i], prompt[:, i], goal[:, i])
            if i + 1 < n:
                logits = self(goal[:, i : i + 1], cache, copy_bias)[:, -1]
        return goal.view(b, num_samples, n)
