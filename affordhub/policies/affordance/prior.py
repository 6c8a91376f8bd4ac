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
            config.prior_copy_current,
        )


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
        self.length = 0  # number of positions filled so far

    def nbytes(self) -> int:
        """Memory held by the cache."""
        return self.data.numel() * self.data.element_size() + self.tokens.numel() * self.tokens.element_size()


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
    """Decoder-only Transformer over [current codes ; goal codes]."""

    def __init__(self, config: PriorConfig):
        super().__init__()
        self.config = config
        self.token_embedding = nn.Embedding(config.vocab_size, config.n_embd)
        self.position_embedding = nn.Embedding(config.num_codes, config.n_embd)
        self.segment_embedding = nn.Embedding(2, config.n_embd)
        if config.copy_current:
            self.aligned_embedding = nn.Embedding(
                config.vocab_size, config.n_embd
            )  # current code of the cell predicted
            self.copy_gate = nn.Linear(config.n_embd, 1)  # logit of "copy the current code" per goal cell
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
        return 2 * self.config.num_codes

    def forward(self, tokens: torch.Tensor, cache: KVCache | None = None, copy_bias: float = 0.0) -> torch.Tensor:
        """Logits (B, T, vocab) for the next token after each of `tokens` (B, T) of the [current ; goal] sequence.

        With a cache, `tokens` continue the sequence at position `cache.length` and the cache advances. With the
        copy path the logits are normalised log-probabilities (softmax, sampling and cross-entropy are unchanged);
        `copy_bias` is added to the copy gate's logit (a sampling-time knob: < 0 copies less, > 0 more).
        """
        start = cache.length if cache is not None else 0
        t = tokens.shape[1]
        if start + t > self.sequence_length:
            raise ValueError(f"sequence of {start + t} tokens exceeds the prior's {self.sequence_length}")
        sequence = tokens
        if cache is not None:
            cache.tokens[:, start : start + t] = tokens
            sequence = cache.tokens[:, : start + t]
        n = self.config.num_codes
        positions = torch.arange(start, start + t, device=tokens.device)
        x = (
            self.token_embedding(tokens)
            + self.position_embedding(positions % n)
            + self.segment_embedding(positions // n)
        )
        # position j predicts token j + 1, which is goal cell j + 1 - n from position n - 1 on
        goal_cells = positions[positions >= n - 1] + 1 - n
        predicts_goal = slice(t - len(goal_cells), t)
        if self.config.copy_current and len(goal_cells):
            current = sequence[:, goal_cells]  # the current code of each predicted goal cell (B, t_goal)
            x = torch.cat([x[:, : predicts_goal.start], x[:, predicts_goal] + self.aligned_embedding(current)], 1)
        x = self.drop(x)
        for layer, block in enumerate(self.blocks):
            x = block(x, cache.data[layer] if cache is not None else None, start)
        if cache is not None:
            cache.length = start + t
        h = self.ln_f(x)
        logits = self.head(h)
        if not self.config.copy_current or not len(goal_cells):
            return logits
        return torch.cat(
            [
                logits[:, : predicts_goal.start].float(),
                self._mix_copy(logits[:, predicts_goal], h[:, predicts_goal], current, copy_bias),
            ],
            1,
        )

    def _mix_copy(
        self, logits: torch.Tensor, hidden: torch.Tensor, current: torch.Tensor, copy_bias: float = 0.0
    ) -> torch.Tensor:
        """log((1 - g) softmax(logits) + g onehot(current)), g = sigmoid(copy_gate(hidden) + copy_bias), in float32."""
        gate = self.copy_gate(hidden).float() + copy_bias  # (B, T, 1)
        log_probs = torch.log_softmax(logits.float(), -1) + F.logsigmoid(-gate)
        index = current.unsqueeze(-1)
        copied = torch.logaddexp(log_probs.gather(-1, index), F.logsigmoid(gate))
        return log_probs.scatter(-1, index, copied)

    def loss(self, current_codes: torch.Tensor, goal_codes: torch.Tensor) -> torch.Tensor:
        """Mean cross-entropy (nats per code) of the goal codes given the current codes; both (B, num_codes)."""
        sequence = torch.cat([current_codes, goal_codes], dim=1)
        logits = self(sequence[:, :-1])[:, self.config.num_codes - 1 :]
        return F.cross_entropy(logits.float().reshape(-1, logits.shape[-1]), goal_codes.reshape(-1))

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

        Rows are expanded to B * N sequences that share one prefill-and-decode pass over a preallocated cache.
        `generator`: one generator for the batch, or B generators, one per row (`affordhub.utils.generators`):
        row i's samples then draw from generator i only. `copy_bias` shifts the copy gate's logit (see `forward`);
        it needs the copy path.
        """
        if copy_bias and not self.config.copy_current:
            raise ValueError("copy_bias needs a prior with the copy path (prior_copy_current)")
        b, n = current_codes.shape[0], self.config.num_codes
        if current_codes.shape[1] != n:
            raise ValueError(f"expected {n} current codes per image, got {current_codes.shape[1]}")
        generator = per_image_generators(generator, b) or generator
        prompt = current_codes.repeat_interleave(num_samples, dim=0)
        dtype = next(self.parameters()).dtype
        if torch.is_autocast_enabled(prompt.device.type):
            dtype = torch.get_autocast_dtype(prompt.device.type)
        cache = KVCache(self.config, prompt.shape[0], self.sequence_length - 1, prompt.device, dtype)
        goal = torch.empty(prompt.shape[0], n, dtype=torch.long, device=prompt.device)
        logits = self(prompt, cache, copy_bias)[:, -1]
        for i in range(n):
            goal[:, i] = sample_from_logits(logits, temperature, top_k, top_p, generator)
            if i + 1 < n:
                logits = self(goal[:, i : i + 1], cache, copy_bias)[:, -1]
        return goal.view(b, num_samples, n)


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
