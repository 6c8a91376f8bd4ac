"""Goal-sampling speed of the affordance prior: KV-cached decoding against a GPT-2 peer, full recomputation and the
memory-read limit.

For each preset (`paper`, `small`) and batch size (goals sampled together), on the same random weights (speed does
not depend on the values):

- cached (ours): prefill of the current image's codes, then `--decode-steps` single-token steps on the preallocated
  cache; the per-goal time is extrapolated as prefill + num_codes x (mean step time), divided by the batch.
- GPT-2 peer: `transformers.GPT2LMHeadModel` of the same size (layers, heads, width, feed-forward, vocab,
  positions) with its own `generate(do_sample=True)`: one call for 1 new token, one for 1 + `--decode-steps`; the
  step is their difference over the steps, extrapolated the same way. Needs `pip install -e ".[bench]"`; skipped
  with a message otherwise.
- Steadiness: every repeat times ours and the peer back to back (their order alternating), so both see the same
  machine; per repeat the time ratio ours / GPT-2; printed are the median over `--repeats` and the spread
  (min - max) of each figure. Targets (batch 8, fp32): ours / GPT-2 time <= 0.5 as a median over repeats.
- recompute: every step runs the whole sequence again (nanoGPT-style sampling without a cache), timed once at the
  prefix lengths of the first, middle and last goal token and integrated over the num_codes steps.
- memory-read limit: a decode step must read the weights and the keys and values cached so far; at the memory
  bandwidth measured here (a large tensor copy, bytes read + written per second) the step cannot take less than
  (weight bytes + mean cached K/V bytes per step) / bandwidth. Printed: ours' step / that limit (target <= 1.5).

Also the memory of the KV cache at each batch size. All figures are measured in this run, on this machine;
extrapolated ones say so. The last lines (`result: ...`) are what `benchmarks/run_all.py` records.

    python benchmarks/sample.py                                   # both presets, batch 1 and 8
    python benchmarks/sample.py --presets paper --batch-sizes 8 --threads 2 --repeats 5
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

# Waiting OpenMP threads sleep instead of spinning, as under the `affordhub` command (affordhub/utils/threads.py):
# on a loaded machine a spinning thread that loses its core holds up every step of the others, for ours and the
# GPT-2 peer alike. Read when torch is imported, so it is set first.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import torch  # noqa: E402

from affordhub.policies.affordance import AffordanceConfig  # noqa: E402
from affordhub.policies.affordance.prior import AffordancePrior, KVCache, PriorConfig, sample_from_logits  # noqa: E402

RATIO_TARGET = 0.5  # ours / GPT-2 time at batch 8, median over repeats
LIMIT_TARGET = 1.5  # ours' decode step / the memory-read limit


def timed(fn, repeats: int = 1) -> float:
    """Best wall time of `repeats` calls, in seconds."""
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best


def memory_bandwidth(megabytes: int = 256, repeats: int = 5) -> float:
    """Bytes per second a large tensor copy moves on this machine (read + written), best of `repeats`."""
    source = torch.ones(megabytes * 2**20 // 4)
    target = torch.empty_like(source)
    seconds = timed(lambda: target.copy_(source), repeats)
    return 2 * source.numel() * source.element_size() / seconds


@torch.no_grad()
def cached_timing(prior: AffordancePrior, batch: int, decode_steps: int, generator) -> tuple[float, float, int]:
    """(seconds per goal, mean seconds per decode step, cache bytes) of one batched cached sampling."""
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


def memory_read_limit(prior: AffordancePrior, batch: int, bandwidth: float) -> float:
    """The least seconds a decode step can take: its weights and the mean cached K/V read once at `bandwidth`."""
    config = prior.config
    weights = sum(p.numel() * p.element_size() for p in prior.parameters())
    mean_positions = config.num_codes + (config.num_codes - 1) / 2  # the cache fills from n to 2n - 1 positions
    kv = config.n_layer * 2 * batch * config.n_embd * mean_positions * 4  # fp32 keys and values
    return (weights + kv) / bandwidth


class Gpt2Peer:
    """The same-sized GPT-2 of `transformers`, sampling with `generate`."""

    def __init__(self, config: PriorConfig):
        from transformers import GPT2Config, GPT2LMHeadModel

        self.config = config
        self.model = GPT2LMHeadModel(
            GPT2Config(
                n_layer=config.n_layer,
                n_head=config.n_head,
                n_embd=config.n_embd,
                n_inner=config.ffn_dim,
                vocab_size=config.vocab_size,
                n_positions=2 * config.num_codes,
                bos_token_id=None,
                eos_token_id=None,
                attn_implementation="sdpa",
            )
        ).eval()

    @torch.no_grad()
    def timing(self, batch: int, decode_steps: int) -> float:
        """Seconds per goal of one measurement (NaN when the longer call was not slower: timing noise)."""
        n = self.config.num_codes
        prompt = torch.randint(0, self.config.vocab_size, (batch, n))
        mask = torch.ones_like(prompt)

        def generate(new_tokens: int) -> float:
            start = time.perf_counter()
            self.model.generate(
                input_ids=prompt,
                attention_mask=mask,
                do_sample=True,
                top_k=0,
                max_new_tokens=new_tokens,
                min_new_tokens=new_tokens,
                pad_token_id=0,
            )
            return time.perf_counter() - start

        prefill_and_one = generate(1)
        step = (generate(decode_steps + 1) - prefill_and_one) / decode_steps
        if step <= 0:
            return float("nan")
        return (prefill_and_one + (n - 1) * step) / batch


def spread(values: list[float]) -> str:
    """ "median (min - max)" of the finite values."""
    finite = sorted(v for v in values if v == v)
    if not finite:
        return "-"
    return f"{statistics.median(finite):.3f} ({finite[0]:.3f} - {finite[-1]:.3f})"


def measure(prior: AffordancePrior, peer: Gpt2Peer | None, batch: int, decode_steps: int, repeats: int) -> dict:
    """Ours and the peer interleaved `repeats` times: per-repeat seconds per goal, ours' step, the ratios."""
    generator = torch.Generator().manual_seed(0)
    ours, steps, peers, cache_bytes = [], [], [], 0
    for repeat in range(repeats):
        order = ("ours", "peer") if repeat % 2 == 0 else ("peer", "ours")
        for who in order:
            if who == "ours":
                per_goal, step, cache_bytes = cached_timing(prior, batch, decode_steps, generator)
                ours.append(per_goal)
                steps.append(step)
            elif peer is not None:
                peers.append(peer.timing(batch, decode_steps))
    ratios = [o / p for o, p in zip(ours, peers) if p == p]
    return {"ours": ours, "steps": steps, "peer": peers, "ratios": ratios, "cache_bytes": cache_bytes}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--presets", nargs="+", default=["small", "paper"], choices=["small", "paper"])
    parser.add_argument("--batch-sizes", nargs="+", type=int, default=[1, 8])
    parser.add_argument("--decode-steps", type=int, default=64, help="decode steps timed per measurement")
    parser.add_argument(
        "--threads",
        type=int,
        default=torch.get_num_threads(),
        help="torch CPU threads (on a shared, loaded machine 1 thread is far less noisy)",
    )
    parser.add_argument("--repeats", type=int, default=5, help="interleaved measurements of ours and GPT-2")
    parser.add_argument("--no-recompute", action="store_true", help="leave out the no-cache recomputation")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    try:
        import transformers
    except ImportError:
        transformers = None
    bandwidth = memory_bandwidth()
    print(
        f"OMP_WAIT_POLICY {os.environ['OMP_WAIT_POLICY']}, torch {torch.__version__}, transformers {transformers.__version__ if transformers else '(not installed)'}, "
        f"{args.threads} CPU thread(s), fp32; {args.decode_steps} decode steps per measurement, {args.repeats} "
        f"repeats, ours and GPT-2 interleaved; memory bandwidth (copy) {bandwidth / 1e9:.1f} GB/s; per-goal times "
        "are extrapolated to the full goal; median (min - max) over repeats"
    )
    header = (
        f"{'preset':7} {'batch':>5} {'cached s/goal':>24} {'GPT-2 generate s/goal':>24} {'ours / GPT-2 time':>24} "
        f"{'step / limit':>12} {'recompute / cached':>18} {'KV cache MiB':>12}"
    )
    print(header)
    print("-" * len(header))
    results = []
    for preset in args.presets:
        prior_config = PriorConfig.from_affordance_config(AffordanceConfig.from_preset(preset, device="cpu"))
        torch.manual_seed(0)
        prior = AffordancePrior(prior_config).eval()
        peer = Gpt2Peer(prior_config) if transformers else None
        for batch in args.batch_sizes:
            measured = measure(prior, peer, batch, args.decode_steps, args.repeats)
            limit = memory_read_limit(prior, batch, bandwidth)
            step_over_limit = statistics.median(measured["steps"]) / limit
            cached = statistics.median(measured["ours"])
            recompute = (
                "-" if args.no_recompute else f"{recompute_per_goal(prior, batch, torch.Generator()) / cached:17.1f}x"
            )
            print(
                f"{preset:7} {batch:5d} {spread(measured['ours']):>24} {spread(measured['peer']):>24} "
                f"{spread(measured['ratios']):>24} {step_over_limit:11.2f}x {recompute:>18} "
                f"{measured['cache_bytes'] / 2**20:12.1f}",
                flush=True,
            )
            results.append((preset, batch, measured, step_over_limit))
    for preset, batch, measured, step_over_limit in results:
        if measured["ratios"]:
            print(
                f"result: ours / GPT-2 time, {preset} batch {batch}: {statistics.median(measured['ratios']):.3f} "
                f"(min {min(measured['ratios']):.3f}, max {max(measured['ratios']):.3f}, {len(measured['ratios'])} "
                f"repeats; target <= {RATIO_TARGET})"
            )
        print(
            f"result: ours' step / memory-read limit, {preset} batch {batch}: {step_over_limit:.3f} (target <= {LIMIT_TARGET})"
        )
    if transformers is None:
        print("GPT-2 peer skipped: transformers is not installed (pip install -e '.[bench]').")


if __name__ == "__main__":
    main()
