import torch, numpy as np, sys
from affordhub.policies.affordance import AffordancePolicy
from affordhub.metrics.scenes import make_scenes
from affordhub.data import PairGap
from affordhub.data.pairs import FramePairDataset
from affordhub.utils.images import to_float
pol = AffordancePolicy.from_pretrained(sys.argv[1]).eval()
scenes = make_scenes(24, seed=0) if True else None
imgs = to_float(np.stack([s.image for s in scenes]))
table = imgs[0, :, 2, 2]  # table colour from a corner pixel
def objmask(x):  # (B,3,H,W) -> cell object fraction (B,64)
    m = ((x - table[None, :, None, None]).abs().sum(1, keepdim=True) > 0.25).float()
    return torch.nn.functional.adaptive_avg_pool2d(m, (8, 8)).flatten(1)
def plan_stats(plans, cur):
    occ = objmask(cur)  # (B,64)
    obj, tab, none = 0, 0, 0
    for b in range(plans.shape[0]):
        for c in plans[b].tolist():
            if c == 64: none += 1
            elif occ[b, c] > 0.05: obj += 1
            else: tab += 1
    t = obj + tab + none
    return f"object cells {obj/t:.2f}, table cells {tab/t:.2f}, none {none/t:.2f}; plans with no object cell {np.mean([all(occ[b, c] <= 0.05 for c in plans[b].tolist() if c < 64) for b in range(plans.shape[0])]):.2f}"
# sampled plans on the eval scenes
codes = pol.encode(imgs).flatten(1)
prior = pol.prior
n, p = 64, prior.config.plan_cells
from affordhub.policies.affordance.prior import KVCache, sample_from_logits
prompt = codes.repeat_interleave(8, 0)
cache = KVCache(prior.config, prompt.shape[0], prior.sequence_length - 1, "cpu", torch.float32)
with torch.no_grad():
    logits = prior(prompt, cache)[:, -1]
    plan = torch.empty(prompt.shape[0], p, dtype=torch.long)
    g = torch.Generator().manual_seed(0)
    for s in range(p):
        plan[:, s] = sample_from_logits(prior._plan_constraints(logits, plan[:, :s]), generator=g)
        logits = prior(plan[:, s:s+1], cache)[:, -1]
print("sampled on eval scenes:", plan_stats(plan, imgs.repeat_interleave(8, 0)))
ds = FramePairDataset(["/work/gq/data/sim400"], gap=PairGap.start(0.5), image_size=64, split="holdout")
items = [ds[i] for i in range(0, len(ds), max(1, len(ds)//200))][:200]
cur = torch.stack([it["observation.image"] for it in items]); goal = torch.stack([it["observation.goal_image"] for it in items])
print("true plans of held-out pairs:", plan_stats(pol.change_plan(cur, goal), cur))
codes = pol.encode(cur).flatten(1)
prompt = codes.repeat_interleave(2, 0)
cache = KVCache(prior.config, prompt.shape[0], prior.sequence_length - 1, "cpu", torch.float32)
with torch.no_grad():
    logits = prior(prompt, cache)[:, -1]
    plan = torch.empty(prompt.shape[0], p, dtype=torch.long)
    for s in range(p):
        plan[:, s] = sample_from_logits(prior._plan_constraints(logits, plan[:, :s]), generator=g)
        logits = prior(plan[:, s:s+1], cache)[:, -1]
print("sampled on held-out training-like scenes:", plan_stats(plan, cur.repeat_interleave(2, 0)))
print("codes used by eval scenes vs held-out scenes:", len(set(pol.encode(imgs).flatten().tolist())), len(set(codes.flatten().tolist())))
