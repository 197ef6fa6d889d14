"""Hill climbing in the Pusher arm's joint space, shared by the Pusher scripts
(`from pusher_ik import hill_climb`; they run from scripts/)."""
import numpy as np


def hill_climb(cost, q, lo, hi, rng, step, iters, floor=0.002, decay=0.998):
    """Joint angles within [lo, hi] that lower `cost` from `q`: Gaussian steps
    whose size shrinks by `decay` (down to `floor`) after each step that does
    not help, kept when they do. Returns (q, cost(q))."""
    v = cost(q)
    for _ in range(iters):
        q2 = np.clip(q + rng.normal(0, step, len(q)), lo, hi)
        v2 = cost(q2)
        if v2 < v:
            q, v = q2, v2
        else:
            step = max(floor, step * decay)
    return q, v
