"""Goal-sampling speed of the affordance prior: KV-cached decoding against full recomputation, and a GPT-2 peer.

For the `paper` and `small` presets, at batch 1 and 8 (goals sampled together), on the same random weights
(speed does not depend on the values):

- cached: prefill of the current image's codes, then `--decode-steps` single-token steps on the preallocated
  cache; the per-goal time is extrapolated as prefill + num_codes x (mean step time), divided by the batch.
- recompute: every step runs the whole sequence again (nanoGPT-style sampling without a cache). A step costs
  one forward pass over the current prefix; it is timed at the prefix lengths of the first, middle and last
  goal token and integrated over the num_codes steps (trapezoid rule).
- GPT-2 peer: `transformers.GPT2LMHeadModel` of the same size (layers, heads, width, feed-forward, vocab,
  positions) with its own `generate(do_sample=True)` for the same number of new tokens, extrapolated the
  same way. Needs `pip install -e ".[bench]"`; skipped with a message otherwise.

Also prints the memory of the KV cache at each batch size. All figures are measured in this run, on this
machine; extrapolated ones say so.

    python benchmarks/sample.py                      # both presets, batch 1 and 8
    python benchmarks/sample.py --presets small --decode-steps 64
"""

from __future__ import annotations

import argparse
import math
import time

import torch

from affordhub.policies.affordance import AffordanceConfig
from affordhub.policies.affordance.prior import AffordancePrior, KVCache, PriorConfig, sample_from_logits


def timed(fn, repeats: int = 1) -> float:
    """Best wall time of `repeats` calls, in seconds."""
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best


@torch.no_grad()
def cached_per_goal(prior: AffordancePrior, batch: int, decode_steps: int, generator) -> tuple[float, float, int]:
    """(seconds per goal, mean seconds per decode step, cache bytes) for batched cached sampling."""
    n = prior.config.num_codes
    prompt = torch.randint(0, prior.config.vocab_size, (batch, n), generator=generator)
    cache = KVCache(prior.config, batch, 2 * n - 1, "cpu", torch.float32)
    start = time.perf_counter()
    logits = prior(prompt, cache)[:, -1]
    prefill = time.perf_counter() - start
    token = sample_from_logits(logits, generator=generator)[:, None]
    start = time.perf_counter()
    for _ in range(decode_steps):
        token = sample_from_logits(prior(token, cache)[:, -1], generator=generator)[:, None]
    step = (time.perf_counter() - start) / decode_steps
    return (prefill + n * step) / batch, step, cache.nbytes()


@torch.no_grad()
def recompute_per_goal(prior: AffordancePrior, batch: int, generator) -> float:
    """Seconds per goal when every decoding step re-runs the full prefix (no cache)."""
    n = prior.config.num_codes
    lengths = [n, n + n // 2, 2 * n - 1]
    step_times = []
    for length in lengths:
        tokens = torch.randint(0, prior.config.vocab_size, (batch, length), generator=generator)
        step_times.append(timed(lambda tokens=tokens: sample_from_logits(prior(tokens)[:, -1], generator=generator)))
    first_half = (step_times[0] + step_times[1]) / 2 * (n // 2)
    second_half = (step_times[1] + step_times[2]) / 2 * (n - n // 2)
    return (first_half + second_half) / batch


@torch.no_grad()
def gpt2_per_goal(config: PriorConfig, batch: int, decode_steps: int, repeats: int) -> float | None:
    """Seconds per goal for the same-sized GPT-2 of `transformers` with `generate`, or None if not installed."""
    try:
        from transformers import GPT2Config, GPT2LMHeadModel
    except ImportError:
        return None
    n = config.num_codes
    gpt2 = GPT2LMHeadModel(
        GPT2Config(
            n_layer=config.n_layer,
            n_head=config.n_head,
            n_embd=config.n_embd,
            n_inner=config.ffn_dim,
            vocab_size=config.vocab_size,
            n_positions=2 * n,
            bos_token_id=None,
            eos_token_id=None,
            attn_implementation="sdpa",
        )
    ).eval()
    prompt = torch.randint(0, config.vocab_size, (batch, n))
    mask = torch.ones_like(prompt)

    def generate(new_tokens: int):
        gpt2.generate(
            input_ids=prompt,
            attention_mask=mask,
            do_sample=True,
            top_k=0,
            max_new_tokens=new_tokens,
            min_new_tokens=new_tokens,
            pad_token_id=0,
        )

    prefill_and_one = timed(lambda: generate(1), repeats)
    total = timed(lambda: generate(decode_steps + 1), repeats)
    step = (total - prefill_and_one) / decode_steps
    if step <= 0:  # the longer run was not slower: timing noise (a loaded machine); no figure rather than a wrong one
        return float("nan")
    return (prefill_and_one + (n - 1) * step) / batch


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--presets", nargs="+", default=["small", "paper"], choices=["small", "paper"])
    parser.add_argument("--batch-sizes", nargs="+", type=int, default=[1, 8])
    parser.add_argument("--decode-steps", type=int, default=32, help="decode steps timed per setting")
    parser.add_argument(
        "--threads",
        type=int,
        default=torch.get_num_threads(),
        help="torch CPU threads (on a shared, loaded machine 1 thread is far less noisy)",
    )
    parser.add_argument("--repeats", type=int, default=2, help="best of this many runs for cached and GPT-2 timings")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    print(
        f"torch {torch.__version__}, {args.threads} CPU thread(s), fp32; decode steps timed: {args.decode_steps} "
        f"(best of {args.repeats}); per-goal times are extrapolated to the full goal"
    )
    header = (
        f"{'preset':7} {'batch':>5} {'cached s/goal':>14} {'recompute s/goal':>17} {'speed-up':>9} "
        f"{'GPT-2 generate s/goal':>22} {'vs GPT-2':>9} {'KV cache MiB':>13}"
    )
    print(header)
    print("-" * len(header))
    for preset in args.presets:
        prior_config = PriorConfig.from_affordance_config(AffordanceConfig.from_preset(preset, device="cpu"))
        torch.manual_seed(0)
        prior = AffordancePrior(prior_config).eval()
        for batch in args.batch_sizes:
            generator = torch.Generator().manual_seed(0)
            cached, _, cache_bytes = min(
                cached_per_goal(prior, batch, args.decode_steps, generator) for _ in range(args.repeats)
            )
            recompute = recompute_per_goal(prior, batch, generator)
            peer = gpt2_per_goal(prior_config, batch, args.decode_steps, args.repeats)
            if peer is None:
                peer_text = f"{'skipped':>22} {'-':>9}"
            elif math.isnan(peer):
                peer_text = f"{'noisy, rerun':>22} {'-':>9}"
            else:
                peer_text = f"{peer:22.3f} {peer / cached:8.2f}x"
            print(
                f"{preset:7} {batch:5d} {cached:14.3f} {recompute:17.3f} {recompute / cached:8.1f}x "
                f"{peer_text} {cache_bytes / 2**20:13.1f}",
                flush=True,
            )
    try:
        import transformers  # noqa: F401
    except ImportError:
        print("GPT-2 peer skipped: transformers is not installed (pip install -e '.[bench]').")


if __name__ == "__main__":
    main()
