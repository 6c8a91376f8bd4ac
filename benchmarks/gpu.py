"""What a GPU run must show, in one command of at most about 8 minutes on one GPU, needing nothing but the
repository (GPT-2 needs the `bench` extra, `pip install -e ".[bench]"`, and is skipped with a message without it):

1. training throughput (samples/s) of the `paper` preset's VQ-VAE and prior, through `accelerate`, with bf16
   autocast against fp32, on random images (speed does not depend on the values);
2. the sampler at batch 1, 8, 64 and 256: goals/s of KV-cached sampling (prefill, then `--decode-steps` timed
   single-token steps, extrapolated to the goal's num_codes tokens), the KV cache's memory, and the same-sized GPT-2
   `generate` (one call for 1 new token, one for 1 + `--decode-steps`, extrapolated the same way), fp32 and bf16;
3. the decode step compiled (`torch.compile`, default mode, and `reduce-overhead`, which runs it through CUDA graphs)
   against eager, at batch 8 and 256: the speed-up where it helps, or why it could not run.

Every section stops where the time budget (`--budget-s`, default 480) runs out and says what it left out. Prints the
tables and `result: NAME: VALUE (target ...)` lines, and writes OUT/gpu.json and OUT/gpu.md (`record.py`; default
docs/results/benchmarks). Without a CUDA GPU it exits at once with a one-line message.

    python benchmarks/gpu.py [--out docs/results/benchmarks] [--budget-s 480]
    python benchmarks/gpu.py --cpu-check      # every section at toy size on the CPU: checks the script, measures nothing
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import torch

HERE = Path(__file__).resolve().parent
GOALS_PER_S_TARGET = 200.0  # paper preset, batch 256, on an H100


class Budget:
    """The wall-clock budget of the whole run."""

    def __init__(self, seconds: float):
        self.deadline = time.perf_counter() + seconds

    def left(self) -> float:
        """Seconds left."""
        return self.deadline - time.perf_counter()


def synchronize(device: str) -> None:
    """Wait for the device's queued work (timings on a GPU need it)."""
    if device == "cuda":
        torch.cuda.synchronize()


def training_throughput(preset: str, stage: str, precision: str, batch: int, steps: int, device: str) -> float:
    """Samples/s of `steps` optimizer steps of the `stage` part ("vqvae" or "prior") after two warm-up steps."""
    from accelerate import Accelerator
    from accelerate.state import AcceleratorState

    from affordhub.keys import OBS_GOAL_IMAGE, OBS_IMAGE
    from affordhub.policies.affordance import AffordanceConfig, AffordancePolicy

    # accelerate keeps one state per process; both precisions in one process reset it in between (as its tests do)
    AcceleratorState._reset_state(reset_partial_state=True)
    accelerator = Accelerator(cpu=device == "cpu", mixed_precision=precision)
    config = AffordanceConfig.from_preset(preset, device=device, stage=stage)
    config.use_amp = precision == "bf16"
    torch.manual_seed(0)
    policy = AffordancePolicy(config)
    optimizer = config.get_optimizer_preset().build(policy.get_optim_params())
    policy, optimizer = accelerator.prepare(policy, optimizer)
    policy.train()
    size = config.image_size
    batch_data = {
        OBS_IMAGE: torch.rand(batch, 3, size, size, device=accelerator.device),
        OBS_GOAL_IMAGE: torch.rand(batch, 3, size, size, device=accelerator.device),
    }
    warmup = 2
    for step in range(warmup + steps):
        if step == warmup:
            synchronize(device)
            started = time.perf_counter()
        with accelerator.autocast():
            loss, _ = policy(batch_data)
        accelerator.backward(loss)
        optimizer.step()
        optimizer.zero_grad(set_to_none=True)
    synchronize(device)
    return steps * batch / (time.perf_counter() - started)


def build_prior(preset: str, dtype: torch.dtype, device: str):
    """The preset's prior on random weights, in `dtype` on `device`."""
    from affordhub.policies.affordance import AffordanceConfig
    from affordhub.policies.affordance.prior import AffordancePrior, PriorConfig

    config = PriorConfig.from_affordance_config(AffordanceConfig.from_preset(preset, device="cpu"))
    torch.manual_seed(0)
    return AffordancePrior(config).eval().to(device=device, dtype=dtype)


@torch.no_grad()
def sampler_timing(prior, batch: int, decode_steps: int, dtype: torch.dtype, device: str, step_fn=None) -> tuple:
    """(goals/s extrapolated to the whole goal, seconds per decode step, cache bytes) of cached sampling."""
    from affordhub.policies.affordance.prior import KVCache, sample_from_logits

    config = prior.config
    n = config.num_codes
    step_fn = prior if step_fn is None else step_fn
    generator = torch.Generator(device=device).manual_seed(0)
    prompt = torch.randint(0, config.vocab_size, (batch, n), generator=generator, device=device)
    cache = KVCache(config, batch, 2 * n - 1, device, dtype)
    synchronize(device)
    started = time.perf_counter()
    token = sample_from_logits(prior(prompt, cache)[:, -1].float(), generator=generator)[:, None]
    synchronize(device)
    prefill = time.perf_counter() - started
    started = time.perf_counter()
    for _ in range(decode_steps):
        token = sample_from_logits(step_fn(token, cache)[:, -1].float(), generator=generator)[:, None]
    synchronize(device)
    step = (time.perf_counter() - started) / decode_steps
    return batch / (prefill + n * step), step, cache.nbytes()


def gpt2_goals_per_s(prior, batch: int, decode_steps: int, dtype: torch.dtype, device: str) -> float | None:
    """Goals/s of the same-sized GPT-2 `generate`, extrapolated like ours (None without transformers)."""
    try:
        from transformers import GPT2Config, GPT2LMHeadModel
    except ImportError:
        return None
    config = prior.config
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
    )
    gpt2 = gpt2.eval().to(device=device, dtype=dtype)
    prompt = torch.randint(0, config.vocab_size, (batch, n), device=device)

    @torch.no_grad()
    def generate(new_tokens: int) -> float:
        synchronize(device)
        started = time.perf_counter()
        gpt2.generate(
            input_ids=prompt,
            attention_mask=torch.ones_like(prompt),
            do_sample=True,
            top_k=0,
            max_new_tokens=new_tokens,
            min_new_tokens=new_tokens,
            pad_token_id=0,
        )
        synchronize(device)
        return time.perf_counter() - started

    generate(2)  # warm-up
    prefill_and_one = generate(1)
    step = (generate(decode_steps + 1) - prefill_and_one) / decode_steps
    return batch / (prefill_and_one + (n - 1) * max(step, 0.0))


def compiled_step_speedup(prior, batch: int, decode_steps: int, dtype, device: str, mode: str) -> tuple[float, float]:
    """(eager step / compiled step, compile warm-up seconds) of the decode step under `torch.compile(mode=mode)`."""
    _, eager_step, _ = sampler_timing(prior, batch, decode_steps, dtype, device)
    compiled = torch.compile(prior, mode=mode, dynamic=True)
    started = time.perf_counter()
    sampler_timing(prior, batch, 3, dtype, device, step_fn=compiled)  # compiles (and records the graphs)
    warmup = time.perf_counter() - started
    _, compiled_step, _ = sampler_timing(prior, batch, decode_steps, dtype, device, step_fn=compiled)
    return eager_step / compiled_step, warmup


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=HERE.parent / "docs" / "results" / "benchmarks")
    parser.add_argument("--budget-s", type=float, default=480.0, help="wall-clock budget of the whole run")
    parser.add_argument("--decode-steps", type=int, default=64, help="decode steps timed per sampler measurement")
    parser.add_argument("--train-steps", type=int, default=20, help="optimizer steps timed per training measurement")
    parser.add_argument(
        "--cpu-check", action="store_true", help="every section at toy size on the CPU (checks the script only)"
    )
    args = parser.parse_args()
    if not args.cpu_check and not torch.cuda.is_available():
        sys.exit("benchmarks/gpu.py: no CUDA GPU here (torch.cuda.is_available() is False); nothing measured")

    sys.path.insert(0, str(HERE))
    from record import Metric, load_average, write_result

    device = "cpu" if args.cpu_check else "cuda"
    preset = "small" if args.cpu_check else "paper"
    batches = (1, 2) if args.cpu_check else (1, 8, 64, 256)
    train_batches = {"vqvae": 2, "prior": 2} if args.cpu_check else {"vqvae": 128, "prior": 64}
    decode_steps, train_steps = (2, 1) if args.cpu_check else (args.decode_steps, args.train_steps)
    compile_batches = (2,) if args.cpu_check else (8, 256)
    budget, load_before, started = Budget(args.budget_s), load_average(), time.perf_counter()
    lines, metrics = [], []

    def say(text: str = "") -> None:
        print(text, flush=True)
        lines.append(text)

    name = torch.cuda.get_device_name() if device == "cuda" else "CPU (--cpu-check: toy sizes, not a measurement)"
    say(f"{name}, torch {torch.__version__}, preset {preset}; budget {args.budget_s:.0f} s")
    say("\n1. training throughput (samples/s, random images, through accelerate)")
    say(f"{'stage':8} {'batch':>5} {'fp32':>10} {'bf16':>10} {'bf16 / fp32':>12}")
    for stage, batch in train_batches.items():
        if budget.left() < 0.75 * args.budget_s:  # training may take a quarter of the budget
            say(f"{stage:8} left out: the training section's share of the budget is spent")
            continue
        rates = {p: training_throughput(preset, stage, p, batch, train_steps, device) for p in ("no", "bf16")}
        say(f"{stage:8} {batch:5d} {rates['no']:10.1f} {rates['bf16']:10.1f} {rates['bf16'] / rates['no']:11.2f}x")
        metrics += [Metric(f"{stage} training samples/s, {p}", rates[q]) for p, q in (("fp32", "no"), ("bf16", "bf16"))]

    say(f"\n2. sampler: goals/s (extrapolated from {decode_steps} timed decode steps), KV cache, GPT-2 generate")
    say(
        f"{'dtype':6} {'batch':>5} {'ours goals/s':>13} {'GPT-2 goals/s':>14} {'ours / GPT-2':>13} {'KV cache MiB':>13}"
    )
    for dtype, label in ((torch.float32, "fp32"), (torch.bfloat16, "bf16")):
        prior = build_prior(preset, dtype, device)
        sampler_timing(prior, 1, 2, dtype, device)  # warm-up (kernels, allocator)
        for batch in batches:
            if budget.left() < 0.3 * args.budget_s:  # keep the rest for section 3
                say(f"{label:6} {batch:5d} left out: the sampler section's share of the budget is spent")
                continue
            try:
                goals, _, cache_bytes = sampler_timing(prior, batch, decode_steps, dtype, device)
                peer = gpt2_goals_per_s(prior, batch, decode_steps, dtype, device)
            except torch.OutOfMemoryError:
                say(f"{label:6} {batch:5d} out of GPU memory")
                torch.cuda.empty_cache()
                continue
            peer_text = f"{'skipped':>14} {'-':>13}" if peer is None else f"{peer:14.1f} {goals / peer:12.2f}x"
            say(f"{label:6} {batch:5d} {goals:13.1f} {peer_text} {cache_bytes / 2**20:13.1f}")
            target = f">= {GOALS_PER_S_TARGET:g}" if batch == batches[-1] and not args.cpu_check else ""
            metrics.append(Metric(f"goals/s, {preset} batch {batch}, {label}", goals, target))
            if peer is not None:
                metrics.append(Metric(f"ours / GPT-2 goals/s, {preset} batch {batch}, {label}", goals / peer))
        del prior
        if device == "cuda":
            torch.cuda.empty_cache()

    say("\n3. the decode step compiled against eager (bf16)")
    prior = build_prior(preset, torch.bfloat16, device)
    for mode in ("default", "reduce-overhead"):
        for batch in compile_batches:
            if budget.left() < 90:  # a compilation of the paper prior alone can take a minute
                say(f"{mode:16} batch {batch:4d}: left out, the budget is spent")
                continue
            try:
                speedup, warmup = compiled_step_speedup(prior, batch, decode_steps, torch.bfloat16, device, mode)
            except Exception as error:  # a backend that cannot compile this step: say so, measure the rest
                say(f"{mode:16} batch {batch:4d}: could not run ({type(error).__name__}: {str(error)[:120]})")
                continue
            say(
                f"{mode:16} batch {batch:4d}: eager step / compiled step {speedup:.2f}x (compile warm-up {warmup:.0f} s)"
            )
            metrics.append(Metric(f"decode step eager / torch.compile {mode}, batch {batch}", speedup))
    for metric in metrics:
        if metric.target:
            say(
                f"result: {metric.name}: {metric.value:.1f} ({'met' if metric.met else 'not met'}; target {metric.target})"
            )
    wall = time.perf_counter() - started
    say(f"\n{wall:.0f} s")
    if not args.cpu_check:
        write_result(args.out, "gpu", "python benchmarks/gpu.py", metrics, "\n".join(lines), load_before, wall)


if __name__ == "__main__":
    main()
