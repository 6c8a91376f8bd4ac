"""Base interaction rate: how often do random actions touch anything, in each action mode?

For each scene (push, stack, explore), action mode (delta, position) and exploration policy, `--episodes`
episodes at the scene's length (push 75, stack 150, explore 100 steps) with the retreat on, from seeds
0..N-1 (goal / object placement randomized, `goal_index=None`):

- `uniform`: every action component uniform in [-1, 1];
- `noise`: a fixed action (all zeros: in delta mode hold still with the gripper half closed, in position mode the
  centre of the position box) plus N(0, sigma^2) noise per component, clipped to [-1, 1] (`--sigma`, default 0.3).

Reported per cell, from the true simulator state (`affordhub.sim.interaction`): the share of episodes where an
object moved > 2 cm, was lifted > 3 cm, ended resting on another object; the mean final displacement (max over
objects); the share of final (retreated) frames in which every object in the camera's view shows >= 80 % of
its unoccluded pixels, i.e. the arm hides at most 20 % of it (`TableTopSim.object_visibility`); and the share of
final frames with every object in the camera's view at all (not pushed out of the picture or off the table).
Then the two modes side by side. Targets: position mode, uniform actions, push: moved >= 20 %; every cell:
visible >= 95 %.

    python benchmarks/interaction.py [--episodes 200] [--workers 2] [--out /tmp/interaction.jsonl]
        [--summary benchmarks/results/interaction.json]

Results are appended per episode to `--out` (JSON lines) and reused on a rerun, so a killed run resumes; the
per-cell shares and the table go to `--summary` (the measured file kept in the repository).
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np

SCENES = ("push", "stack", "explore")
MODES = ("delta", "position")
POLICIES = ("uniform", "noise")
VISIBLE_SHARE = 0.8  # an object counts as visible with at least this share of its unoccluded pixels
_ENVS: dict = {}


def run_episode(cell: tuple[str, str, str, int, float]) -> dict:
    """One episode of (scene, mode, policy, seed, sigma); returns its statistics as a JSON-ready dict."""
    import gymnasium as gym

    import affordhub.sim.registration  # noqa: F401
    from affordhub.sim import env_id

    scene, mode, policy, seed, sigma = cell
    key = (scene, mode)
    if key not in _ENVS:
        _ENVS[key] = gym.make(env_id(scene), goal_index=None, action_mode=mode, retreat=True)
    env = _ENVS[key]
    env.reset(seed=seed)
    rng = np.random.default_rng([seed, POLICIES.index(policy)])
    started = time.process_time()
    while True:
        uniform = policy == "uniform"
        action = rng.uniform(-1.0, 1.0, 4) if uniform else np.clip(rng.normal(0.0, sigma, 4), -1.0, 1.0)
        _, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            break
    visibility = env.unwrapped.sim.object_visibility("overhead", env.unwrapped.image_size)
    return {
        "scene": scene,
        "mode": mode,
        "policy": policy,
        "seed": seed,
        "sigma": sigma,
        "steps": info["elapsed_steps"],
        "unstable": info["unstable"],
        "interaction": info["interaction"],
        "visibility": [None if np.isnan(v) else float(v) for v in visibility],
        "cpu_s": time.process_time() - started,
    }


def _init_worker() -> None:
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:
        pass


def summarize(rows: list[dict]) -> dict:
    """The shares of one cell."""
    from affordhub.sim.interaction import summarize_interactions

    summary = summarize_interactions([row["interaction"] for row in rows])
    summary["visible"] = float(
        np.mean([all(v >= VISIBLE_SHARE for v in row["visibility"] if v is not None) for row in rows])
    )
    summary["in_view"] = float(np.mean([all(v is not None for v in row["visibility"]) for row in rows]))
    summary["unstable"] = int(sum(row["unstable"] for row in rows))
    summary["cpu_s_per_episode"] = float(np.mean([row["cpu_s"] for row in rows]))
    return summary


def format_table(results: dict, sigma: float) -> str:
    """Markdown table: one row per (scene, policy), delta and position side by side."""
    lines = [
        "| scene | policy | moved delta / position | lifted | stacked | final displacement (cm) | visible | "
        "in view | CPU s/episode |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for scene in SCENES:
        for policy in POLICIES:
            cells = [results.get((scene, mode, policy)) for mode in MODES]
            if any(cell is None for cell in cells):
                continue
            name = "uniform" if policy == "uniform" else f"N(0, {sigma:g}²)"
            counts = " / ".join(str(cell["episodes"]) for cell in cells)

            def pair(key, scale=100.0, digits=0, cells=cells):
                return " / ".join(f"{scale * cell[key]:.{digits}f}" for cell in cells)

            lines.append(
                f"| {scene} ({counts} ep) | {name} | {pair('moved')} % | {pair('lifted')} % | "
                f"{pair('stacked')} % | {pair('mean_final_displacement', digits=1)} | {pair('visible')} % | {pair('in_view')} % | "
                f"{pair('cpu_s_per_episode', scale=1.0, digits=2)} |"
            )
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--episodes", type=int, default=200, help="episodes per (scene, mode, policy) cell")
    parser.add_argument("--sigma", type=float, default=0.3, help="standard deviation of the noise policy")
    parser.add_argument("--scenes", default=",".join(SCENES))
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--out", type=Path, default=Path("/tmp/interaction.jsonl"), help="per-episode JSON lines")
    parser.add_argument(
        "--summary",
        type=Path,
        default=Path("benchmarks/results/interaction.json"),
        help="where the per-cell summary and the table are written",
    )
    args = parser.parse_args()
    from tqdm import tqdm

    scenes = [s for s in args.scenes.split(",") if s]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    done: dict[tuple, dict] = {}
    if args.out.exists():
        for line in args.out.read_text().splitlines():
            if line.strip():
                row = json.loads(line)
                done[(row["scene"], row["mode"], row["policy"], row["seed"], row["sigma"])] = row
    plan = [
        (scene, mode, policy, seed, args.sigma)
        for scene in scenes
        for mode in MODES
        for policy in POLICIES
        for seed in range(args.episodes)
    ]
    todo = [cell for cell in plan if cell not in done]
    started = time.perf_counter()
    with open(args.out, "a") as sink, tqdm(total=len(plan), initial=len(plan) - len(todo), unit="ep") as bar:
        if args.workers > 1:
            pool = multiprocessing.get_context("spawn").Pool(args.workers, initializer=_init_worker)
            results = pool.imap_unordered(run_episode, todo, chunksize=4)
        else:
            pool, results = None, map(run_episode, todo)
        for row in results:
            done[(row["scene"], row["mode"], row["policy"], row["seed"], row["sigma"])] = row
            sink.write(json.dumps(row) + "\n")
            sink.flush()
            bar.update()
        if pool is not None:
            pool.close()
            pool.join()
    cells: dict[tuple, list] = {}
    for cell in plan:
        cells.setdefault(cell[:3], []).append(done[cell])
    summaries = {key: summarize(rows) for key, rows in cells.items()}
    table = format_table(summaries, args.sigma)
    args.summary.parent.mkdir(parents=True, exist_ok=True)
    args.summary.write_text(
        json.dumps(
            {
                "command": f"python benchmarks/interaction.py --episodes {args.episodes} --sigma {args.sigma} "
                f"--workers {args.workers}",
                "cells": [{"scene": s, "mode": m, "policy": p, **summary} for (s, m, p), summary in summaries.items()],
                "table": table,
            },
            indent=2,
        )
        + "\n"
    )
    print(
        f"\n{len(plan)} episodes ({len(todo)} run now in {time.perf_counter() - started:.0f} s wall-clock, "
        f"{args.workers} worker(s)); delta / position side by side:\n"
    )
    print(table)
    push = summaries.get(("push", "position", "uniform"))
    if push is not None:
        print(
            f"\ntarget: position-mode uniform push moves an object in >= 20 % of episodes: {100 * push['moved']:.0f} %"
        )
    print(
        f"target: >= 95 % of final frames show every object (>= 80 % visible): "
        f"lowest cell {100 * min(s['visible'] for s in summaries.values()):.0f} %"
    )


if __name__ == "__main__":
    main()
