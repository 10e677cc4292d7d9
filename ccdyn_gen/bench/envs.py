"""The vector environment's throughput (``ccdyn bench``, section envs): environment steps per
second of :class:`ccdyn_gen.envs.TendonVectorEnv` (Reach, the paper's robot with its actuators
as tendons, dt = 10 ms) for B episodes in one batched stepper call per step, with uniform
random actions, autoresets included, and the process CPU time over the same steps (all
threads: the batched stepper steps on as many threads as CPUs), so that the figure per CPU
second shows what a machine shared with other jobs hides."""
import sys
import time

import numpy as np

#: The batch sizes measured.
BATCHES = (16, 64, 256)


def throughput(num_envs, steps, task="reach", seed=0):
    """(environment steps per second, CPU seconds per wall second) of `steps` vector steps of
    num_envs episodes (after one warm-up step)."""
    from ..envs import TendonVectorEnv
    env = TendonVectorEnv(task, num_envs=num_envs)
    env.reset(seed=seed)
    env.action_space.seed(seed)
    actions = [env.action_space.sample() for _ in range(steps + 1)]
    env.step(actions[0])
    wall, cpu = time.perf_counter(), time.process_time()
    for a in actions[1:]:
        env.step(a)
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    return num_envs * steps / wall, cpu / wall


def main(quick=False, file=sys.stdout, batches=BATCHES):
    try:
        import gymnasium  # noqa: F401
    except ImportError:
        print("(vector environment benchmark unavailable: needs gymnasium, the rl extra)",
              file=file)
        return
    steps = 5 if quick else 50
    print(f"vector environment ccdyn/Reach-v0 (TendonVectorEnv, dt = 10 ms, random actions, "
          f"autoreset), {steps} steps after one warm-up step:", file=file)
    print(file=file)
    print("| B | env steps / s | CPU / wall | env steps / CPU s |", file=file)
    print("| --- | --- | --- | --- |", file=file)
    for B in batches:
        rate, load = throughput(B, steps)
        print(f"| {B} | {rate:.0f} | {load:.2f} | {rate / load:.0f} |", file=file)
        file.flush()


if __name__ == "__main__":
    main(quick="--quick" in sys.argv[1:])
