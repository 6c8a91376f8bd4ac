"""VQ-VAE training speed alone and beside one busy process, under torch's default threads and under affordhub's.

Each run is a fresh process (OpenMP reads its settings when torch is imported) that trains the `small` preset's
VQ-VAE on random 64x64 images at batch 16 (the demo's recipe) for `--steps` Adam steps after two warm-up steps,
and prints steps/s. The settings compared:

- torch default: as many intra-op threads as cores, OpenMP's default (spinning) wait;
- passive, all cores: the same thread count with `OMP_WAIT_POLICY=PASSIVE`;
- affordhub: `affordhub.utils.threads.use_free_cores()` (free cores from the load average, passive wait), what
  every `affordhub` command does first.

"Beside a busy process" runs `python -c 'while 1: pass'` next to it. The 1-minute load average before each run is
printed with its figure: on a machine shared with other work, "alone" is alone only from this benchmark's side.

    python benchmarks/train_threads.py [--steps 10]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

SETTINGS = ("torch default", "passive, all cores", "affordhub")
CLEARED = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OMP_WAIT_POLICY", "GOMP_SPINCOUNT")


def train_steps_per_second(steps: int) -> dict:
    """Steps/s of the VQ-VAE micro-run in this process, with the thread settings torch started with."""
    import torch

    from affordhub.policies.affordance import AffordanceConfig
    from affordhub.policies.affordance.vqvae import VQVAE

    torch.manual_seed(0)
    config = AffordanceConfig.from_preset("small", device="cpu", stage="vqvae")
    model = VQVAE(config)
    optimizer = torch.optim.Adam(model.parameters(), 1e-3)
    images = torch.rand(16, 3, config.image_size, config.image_size)

    def step():
        loss = model(images).loss
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()

    step()
    step()
    started = time.perf_counter()
    for _ in range(steps):
        step()
    seconds = time.perf_counter() - started
    return {"steps_per_s": steps / seconds, "threads": torch.get_num_threads()}


def run_child(setting: str, steps: int) -> None:
    """The child process: apply `setting` before torch is imported, train, print one JSON line."""
    if setting == "affordhub":
        from affordhub.utils.threads import use_free_cores

        use_free_cores()
    elif setting == "passive, all cores":
        os.environ["OMP_WAIT_POLICY"] = "PASSIVE"
    result = train_steps_per_second(steps)
    print(json.dumps(result | {"wait_policy": os.environ.get("OMP_WAIT_POLICY", "default")}), flush=True)


def measure(setting: str, steps: int, busy: bool) -> dict:
    """One child run of `setting`, beside a busy process when `busy`; adds the load averages before it."""
    env = {k: v for k, v in os.environ.items() if k not in CLEARED}
    neighbour = subprocess.Popen([sys.executable, "-c", "while 1: pass"]) if busy else None
    try:
        if neighbour:
            time.sleep(1.0)  # let it take its core
        load = os.getloadavg()
        command = [sys.executable, __file__, "--child", setting, "--steps", str(steps)]
        output = subprocess.run(command, env=env, capture_output=True, text=True, check=True).stdout
    finally:
        if neighbour:
            neighbour.kill()
            neighbour.wait()
    return json.loads(output.strip().splitlines()[-1]) | {"load_1_5_15": [round(x, 2) for x in load]}


def main() -> None:
    """Run every setting alone and beside a busy process; print steps/s, threads, load and the slowdown."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=10)
    parser.add_argument("--child", choices=SETTINGS, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        run_child(args.child, args.steps)
        return
    print(f"cores usable: {len(os.sched_getaffinity(0))}; VQ-VAE small preset, batch 16, {args.steps} steps per run")
    print(f"{'setting':<20} {'beside':<10} {'threads':>7} {'wait':>8} {'steps/s':>8}  load avg 1/5/15 min before")
    for setting in SETTINGS:
        rates = {}
        for busy in (False, True):
            result = measure(setting, args.steps, busy)
            rates[busy] = result["steps_per_s"]
            print(
                f"{setting:<20} {'busy proc' if busy else 'alone':<10} {result['threads']:>7} "
                f"{result['wait_policy']:>8} {result['steps_per_s']:>8.2f}  {result['load_1_5_15']}",
                flush=True,
            )
        print(f"{setting:<20} slowdown beside a busy process: {rates[False] / rates[True]:.1f}x", flush=True)


if __name__ == "__main__":
    main()
