"""How fast can the Pusher arm push the object? A scripted check of why the two
far goals (0.66 / 0.69 m from the object's start) are not reached in the
100-step (5 s) episode (python with `mujoco`; not part of the tests).

The object is a cylinder of 7.9e-6 kg on two slide joints with damping 0.5
(pusher_v5.xml): a contact can give it only a small force, so a hand moving
faster than the object can follow passes through it. For each hand speed the
script solves inverse kinematics for the wrist (the `tips_arm` body, whose
capsules touch the object) along a straight line from just behind the object
towards goal 2 (−x), tracks that path with a joint PD controller (torques
clipped to the actuators' ±2) for 3 s, and prints how far the object moved.
Given a demonstration file, it also prints how fast the experts push: per goal,
the fastest 20-step mean speed of the object in each episode, and the step at
which the object starts to move.

    python scripts/pusher_push_speed.py [demos/pusher6.npz]
"""
import sys

import mujoco
import numpy as np
from pusher_ik import hill_climb

if len(sys.argv) > 1:
    demos = np.load(sys.argv[1])
    obs, mode, episode = demos["obs"], demos["mode"], demos["episode"]
    for k in np.unique(mode):
        fastest, start = [], []
        rows = np.where(mode == k)[0]
        for e in np.unique(episode[rows]):
            p = obs[rows[episode[rows] == e], 17:19]  # the object's (x, y)
            v = np.linalg.norm(np.diff(p, axis=0), axis=1) / 0.05
            if len(v) >= 20:
                fastest.append(np.convolve(v, np.ones(20) / 20, "valid").max())
            start.append(np.argmax(np.linalg.norm(p - p[0], axis=1) > 0.005))
        print(
            f"goal {k}: {len(start)} episodes, fastest 20-step object speed median "
            f"{np.median(fastest):.3f} m/s, max {np.max(fastest):.3f} m/s; "
            f"the object starts moving at step {np.median(start):.0f} (median)"
        )

XML = "crates/imitate-mujoco/assets/pusher_v5.xml"
OBJECT_START = (0.25, -0.05, -0.275)  # slide (0, -0.2) from the body's (0.45, -0.05)
GOAL_X = -0.41  # goal 2
DT = 0.05  # one env step: frame skip 5 of 0.01 s
STEPS = 60  # 3 s of pushing

m = mujoco.MjModel.from_xml_path(XML)
d = mujoco.MjData(m)
tip, obj = m.body("tips_arm").id, m.body("object").id
lo, hi = m.jnt_range[:7, 0], m.jnt_range[:7, 1]
rng = np.random.default_rng(0)


def tip_at(q):
    d.qpos[:7] = q
    mujoco.mj_kinematics(m, d)
    return d.xpos[tip].copy()


def ik(target, q0):
    """Joint angles putting the wrist at `target`: hill climbing within the joint
    ranges, from `q0` (or from 30 random starts when there is none)."""
    best = None
    starts = [q0] if q0 is not None else [rng.uniform(lo, hi) for _ in range(30)]
    def dist(q):
        return np.linalg.norm(tip_at(q) - target)

    for q in starts:
        q, v = hill_climb(dist, q, lo, hi, rng, 0.05 if q0 is not None else 0.3, 1500)
        if best is None or v < best[1]:
            best = (q, v)
    return best


for speed in [0.03, 0.05, 0.07, 0.1, 0.2]:
    start = np.array([OBJECT_START[0] + 0.08, OBJECT_START[1], OBJECT_START[2]])
    path, q, worst = [], None, 0.0
    for k in range(STEPS + 1):
        q, err = ik(start - np.array([speed * DT * k, 0.0, 0.0]), q)
        path.append(q)
        worst = max(worst, err)
    mujoco.mj_resetData(m, d)
    d.qpos[:7] = path[0]
    d.qpos[7:9] = [0.0, -0.2]  # object slide (y, x)
    d.qpos[9:11] = [0.0, -0.86]  # goal 2
    mujoco.mj_forward(m, d)
    x0 = d.xpos[obj][0]
    for k in range(STEPS):
        for sub in range(5):
            target = path[k] + (path[k + 1] - path[k]) * sub / 5
            d.ctrl[:] = np.clip(20.0 * (target - d.qpos[:7]) - 2.0 * d.qvel[:7], -2, 2)
            mujoco.mj_step(m, d)
    moved = x0 - d.xpos[obj][0]
    print(
        f"hand at {speed:.2f} m/s for {STEPS * DT:.0f} s (path error ≤ {worst:.3f} m): "
        f"hand moved {speed * STEPS * DT:.2f} m, object {moved:.3f} m "
        f"({moved / (STEPS * DT):.3f} m/s), hand now {d.xpos[obj][0] - d.xpos[tip][0]:+.3f} m "
        f"from the object's centre in x ({'still behind it' if d.xpos[tip][0] > d.xpos[obj][0] else 'passed through it'})"
    )
