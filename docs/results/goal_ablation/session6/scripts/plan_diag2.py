import torch, numpy as np, sys
from affordhub.policies.affordance import AffordancePolicy
from affordhub.metrics.scenes import make_scenes
from affordhub.data import PairGap
from affordhub.data.pairs import FramePairDataset
from affordhub.utils.images import to_float
pol = AffordancePolicy.from_pretrained(sys.argv[1]).eval()
scenes = make_scenes(24, seed=0)
imgs = to_float(np.stack([s.image for s in scenes]))
ds = FramePairDataset(["/work/gq/data/sim400"], gap=PairGap.start(0.5), image_size=64, split="holdout")
items = [ds[i] for i in range(0, len(ds), max(1, len(ds)//200))][:200]
cur = torch.stack([it["observation.image"] for it in items])
arm = (cur.min(1).values > 0.8).flatten(1).sum(1) > 10  # white gripper pixels in view
def first_none(x):
    codes = pol.encode(x).flatten(1)
    with torch.no_grad():
        logits = pol.prior(codes)[:, -1]
    return logits.softmax(-1)[:, 64]
print("P(first plan token = none): eval scenes %.2f; held-out start frames without the arm %.2f (%d), with it %.2f (%d)" % (
    first_none(imgs).mean(), first_none(cur[~arm]).mean(), (~arm).sum(), first_none(cur[arm]).mean(), arm.sum()))
# objects per image
table = imgs[0, :, 2, 2]
def nobj(x): return (((x - table[None,:,None,None]).abs().sum(1) > 0.25).flatten(1).float().mean(1))
print("object pixel share: eval %.3f, held-out no-arm %.3f" % (nobj(imgs).mean(), nobj(cur[~arm]).mean()))
earm = (imgs.min(1).values > 0.8).flatten(1).sum(1) > 10
print("gripper in view: eval scenes %d of %d; held-out start-0.5 s frames %d of %d" % (earm.sum(), len(earm), arm.sum(), len(arm)))
fl = FramePairDataset(["/work/gq/data/sim400"], gap=PairGap.start(0.0), image_size=64, split="holdout")
fcur = torch.stack([fl[i]["observation.image"] for i in range(len(fl))])
fgoal = torch.stack([fl[i]["observation.goal_image"] for i in range(len(fl))])
farm = (fcur.min(1).values > 0.8).flatten(1).sum(1) > 10
garm = (fgoal.min(1).values > 0.8).flatten(1).sum(1) > 10
print("first frames with the gripper in view %d of %d; last frames %d of %d" % (farm.sum(), len(farm), garm.sum(), len(garm)))
