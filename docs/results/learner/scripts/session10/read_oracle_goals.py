"""Session 10: how well `waypoints.goal_push` reads the oracle goals of 60 exploration scenes (per behaviour: read, median / max error of the start and goal positions).

    python read_oracle_goals.py [IMAGE_SIZE]
"""
import numpy as np, sys
from affordhub.exploration.world import ExplorationWorld, draw_scene, draw_oracle_goal
from affordhub.exploration.waypoints import goal_push
size=int(sys.argv[1]) if len(sys.argv)>1 else 64
w = ExplorationWorld(size)
stats={}
for s in range(60):
    sc = draw_scene(np.random.default_rng([s,0]))
    first = w.reset(sc)
    og = draw_oracle_goal(np.random.default_rng([s,1]), sc)
    goal = w.render_configuration(og.positions, og.yaws)
    p = goal_push(first, goal)
    k = og.behaviour
    st = stats.setdefault(k, [0,0,[],[]])
    st[0]+=1
    if p is None: continue
    st[1]+=1
    i = og.object_index
    st[2].append(np.linalg.norm(p.start_xy - sc.positions[i,:2]))
    st[3].append(np.linalg.norm(p.goal_xy - og.positions[i,:2]))
    none = goal_push(first, first)
    assert none is None
for k,(n,f,a,b) in stats.items():
    print(k, n, f, 'start err median %.3f max %.3f' % (np.median(a), np.max(a)), 'goal err median %.3f max %.3f' % (np.median(b), np.max(b)), 'correct(<3cm) %d' % sum((np.array(a)<0.03)&(np.array(b)<0.03)))
