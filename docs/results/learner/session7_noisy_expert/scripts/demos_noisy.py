"""Session 7: session 6's demos.py with exploration-style noise on the expert: each executed (and recorded) action is
the expert's plus N(0, NOISE^2) per component, clipped to [-1, 1], as `affordhub explore --noise-mode step` adds to
the policy's. The expert re-plans from where the noisy action took it (closed loop). Success is of the noisy run;
"lifted" counts the episodes in which some object rose more than 3 cm above its start height.

python demos_noisy.py OUT.npz  with env NOISE (default 0.5), DEMOS (per task, default 50), CONSISTENT (1: one
behaviour per goal image). Noise drawn from numpy.random.default_rng(NOISE_SEED, default 0).
CONSISTENT=1: every pick_place goal is put on the table (its height set to the resting height before the first
step; the goal image is not used by relabelled BC, whose goal is the final frame) and the expert runs with
`make_expert(env, table_goals="push")`, so a cube moved across the table is always a push; stack stays a pick.
Without it the data are session 5's (pick_place goals up to 15 cm high, always picked; after the retreat the
final frame shows the cube put down, like a push's)."""
import os, sys, time
import numpy as np
import gymnasium as gym
import affordhub.sim.registration  # noqa
from affordhub.sim import env_id
from affordhub.sim.experts import make_expert

per_task, consistent = int(os.environ.get("DEMOS", "50")), os.environ.get("CONSISTENT", "0") == "1"
noise_std, noise = float(os.environ.get("NOISE", "0.5")), np.random.default_rng(int(os.environ.get("NOISE_SEED", "0")))
t0 = time.time()
F_, S_, A_, L_, ok, pushed, lifted = [], [], [], [], {}, 0, {}
for task in ("push", "pick_place", "stack"):
    env = gym.make(env_id(task), goal_index=None, image_size=64, action_mode="position", retreat=True, max_episode_steps=25)
    ok[task] = 0
    for i in range(per_task):
        obs, _ = env.reset(seed=10_000 + i)
        episode = env.unwrapped.episode
        if consistent and task == "pick_place":
            episode.goal_positions[0, 2] = env.unwrapped.sim.objects[0].half_size
            episode.goal_ee_position, episode.goal_gripper_opening = None, 0.08
        expert = make_expert(env.unwrapped, table_goals="push" if consistent else "task")
        expert.reset()
        pushed += type(expert.policy).__name__ == "PushExpert"
        fr, st, ac = [obs["pixels"]], [obs["agent_pos"]], []
        start_z, top_z = env.unwrapped.sim.object_positions()[:, 2].copy(), -np.inf
        for _ in range(25):
            a = np.clip(np.asarray(expert.act(), np.float64) + noise.normal(0.0, noise_std, 4), -1.0, 1.0).astype(np.float32)
            obs, _, term, trunc, info = env.step(a)
            ac.append(a); fr.append(obs["pixels"]); st.append(obs["agent_pos"])
            top_z = max(top_z, float((env.unwrapped.sim.object_positions()[:, 2] - start_z).max()))
            if term or trunc: break
        ok[task] += bool(info["is_success"])
        lifted[task] = lifted.get(task, 0) + (top_z > 0.03)
        F_.append(np.stack(fr)); S_.append(np.stack(st)); A_.append(np.stack(ac)); L_.append(len(ac))
    env.close()
np.savez(sys.argv[1], frames=np.concatenate(F_), states=np.concatenate(S_), actions=np.concatenate(A_), lengths=np.array(L_))
print(f"{sys.argv[1]}: noise {noise_std}, noisy expert success {ok}, an object lifted > 3 cm {lifted}, {pushed} pushes of {len(L_)}, {sum(L_)} actions, {time.time()-t0:.0f}s", flush=True)
