"""POGEMA's environment throughput on the workloads of env_throughput.rs (random actions,
observation radius 4), for side-by-side ratios with panofleet on the same machine.

    python3 -m venv /tmp/pogema && /tmp/pogema/bin/pip install pogema==1.4.0
    /tmp/pogema/bin/python tests/examples/pogema_env_throughput.py [case]

Prints one line per case: agents, map side, density, agent-steps per second.
"""
import sys
import time

import numpy as np
from pogema import GridConfig, pogema_v0

CASES = [(64, 40, 0.3, 2000), (1024, 128, 0.2, 100)]


def measure(agents, size, density, steps):
    config = GridConfig(num_agents=agents, size=size, density=density, obs_radius=4,
                        max_episode_steps=10**9, seed=11, on_target="nothing")
    env = pogema_v0(grid_config=config)
    env.reset()
    rng = np.random.default_rng(0)
    for _ in range(20):
        env.step(rng.integers(0, 5, agents).tolist())
    t0 = time.perf_counter()
    for _ in range(steps):
        env.step(rng.integers(0, 5, agents).tolist())
    secs = time.perf_counter() - t0
    return steps * agents / secs


if __name__ == "__main__":
    only = int(sys.argv[1]) if len(sys.argv) > 1 else None
    for case, (agents, size, density, steps) in enumerate(CASES):
        if only is not None and only != case:
            continue
        print(f"pogema {agents} {size} {density} {measure(agents, size, density, steps):.4e}", flush=True)
