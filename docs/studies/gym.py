"""The figure and numbers of docs/control.md, Gymnasium: the scripted tension-space
Jacobian-transpose policy (ccdyn_gen/envs/policies.py) on ccdyn/Reach-v0 (success rate, steps
to the target, the distance over time) and ccdyn/Track-v0 (the RMS distance to the moving
target after the first second).

    python -m ccdyn_studies.gym docs/figures [--quick]
"""
import json
import sys
import time
from pathlib import Path

import numpy as np


def reach_episodes(n_episodes=50, seed=0):
    """(distance curves, successes, steps) of n_episodes Reach episodes, seeds seed, seed+1,..."""
    from ccdyn_gen.envs import ReachEnv
    from ccdyn_gen.envs.policies import JacobianTransposePolicy
    env = ReachEnv()
    policy = JacobianTransposePolicy(env.task)
    curves, successes, steps = [], [], []
    for k in range(n_episodes):
        obs, _ = env.reset(seed=seed + k)
        curve = [np.linalg.norm(obs[12:15] - obs[15:18])]
        terminated = truncated = False
        while not (terminated or truncated):
            obs, _, terminated, truncated, info = env.step(policy(obs))
            curve.append(info["distance"])
        curves.append(np.array(curve))
        successes.append(bool(terminated and info["status"] == 0))
        steps.append(len(curve) - 1)
    return curves, np.array(successes), np.array(steps)


def track_episodes(n_episodes=5, seed=0, settle=1.0):
    """The distance curves of n_episodes Track episodes and their RMS after `settle` s."""
    from ccdyn_gen.envs import TrackEnv
    from ccdyn_gen.envs.policies import JacobianTransposePolicy
    env = TrackEnv()
    policy = JacobianTransposePolicy(env.task)
    curves = []
    for k in range(n_episodes):
        obs, _ = env.reset(seed=seed + k)
        curve, done = [], False
        while not done:
            obs, _, terminated, truncated, info = env.step(policy(obs))
            curve.append(info["distance"])
            done = terminated or truncated
        curves.append(np.array(curve))
    start = int(round(settle / env.dt))
    rms = [float(np.sqrt(np.mean(c[start:] ** 2))) for c in curves]
    return curves, rms


def gym_study(out="docs/figures", quick=False):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    wall = time.perf_counter()
    reach, success, steps = reach_episodes(10 if quick else 50)
    track, rms = track_episodes(2 if quick else 5)
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 3.8))
    for c in reach:
        a.plot(np.arange(len(c)) * 0.01, 1e3 * c, lw=0.8, color="C0", alpha=0.6)
    a.axhline(5.0, color="k", ls="--", lw=0.8, label="tolerance 5 mm")
    a.set(xlabel="t (s)", ylabel="tip to target (mm)", yscale="log",
          title=f"Reach-v0: {success.sum()}/{len(success)} reached")
    a.legend()
    for c in track:
        b.plot(np.arange(1, len(c) + 1) * 0.01, 1e3 * c, lw=0.8)
    b.set(xlabel="t (s)", ylabel="tip to target (mm)",
          title=f"Track-v0: RMS after 1 s {1e3 * np.mean(rms):.1f} mm")
    fig.tight_layout()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    fig.savefig(out / "gym_policy.png", dpi=110)
    plt.close(fig)
    results = dict(reach_episodes=len(success), reach_successes=int(success.sum()),
                   reach_median_steps=float(np.median(steps[success])) if success.any() else None,
                   reach_max_steps=int(steps[success].max()) if success.any() else None,
                   track_episodes=len(rms), track_rms_mm=[round(1e3 * r, 2) for r in rms],
                   wall_s=round(time.perf_counter() - wall, 1))
    print(json.dumps(results, indent=1))
    return results


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if a != "--quick"]
    gym_study(args[0] if args else "docs/figures", quick="--quick" in sys.argv[1:])
