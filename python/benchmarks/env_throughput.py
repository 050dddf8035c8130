"""Agent-steps per second from Python with random actions, on POGEMA's workloads (observation
radius 4): panofleet's ParallelEnv and VectorEnv, or POGEMA's own PettingZoo env, so the two
run side by side on one machine (POGEMA lives in a venv of its own: it pins an older
Gymnasium).

    python python/benchmarks/env_throughput.py panofleet          # in the venv with panofleet
    python3 -m venv /tmp/pogema && /tmp/pogema/bin/pip install pogema==1.4.0 pettingzoo
    /tmp/pogema/bin/python python/benchmarks/env_throughput.py pogema

Each line: backend, env, agents, map side, density, agent-steps per second. Pin the process
to one core (taskset -c 0) for the one-core figures.
"""

import argparse
import time

import numpy as np

CASES = [(64, 40, 0.3, 1500), (1024, 128, 0.2, 60)]


def timed(step, steps):
    for _ in range(5):
        step()
    t0 = time.perf_counter()
    for _ in range(steps):
        step()
    return time.perf_counter() - t0


def parallel_env(env, agents, steps, seed):
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    names = list(env.possible_agents)

    def step():
        a = rng.integers(0, 5, len(names))
        env.step({n: int(x) for n, x in zip(names, a)})

    return steps * agents / timed(step, steps)


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("backend", choices=["panofleet", "pogema"])
    p.add_argument("--envs", type=int, default=16, help="worlds in panofleet's VectorEnv")
    p.add_argument("--case", type=int, help="run one case (0: 64 agents, 1: 1024 agents)")
    args = p.parse_args()
    for k, (agents, size, density, steps) in enumerate(CASES):
        if args.case is not None and args.case != k:
            continue
        cfg = dict(num_agents=agents, size=size, density=density, obs_radius=4,
                   max_episode_steps=10**6, seed=11)
        if args.backend == "pogema":
            from pogema import GridConfig, pogema_v0

            env = pogema_v0(grid_config=GridConfig(**cfg, on_target="nothing", integration="PettingZoo"))
            rate = parallel_env(env, agents, steps, 11)
            print(f"pogema ParallelEnv {agents} {size} {density} {rate:.4e}", flush=True)
            continue
        import panofleet

        rate = parallel_env(panofleet.ParallelEnv(**cfg), agents, steps, 11)
        print(f"panofleet ParallelEnv {agents} {size} {density} {rate:.4e}", flush=True)
        vec = panofleet.VectorEnv(args.envs, **cfg)
        vec.reset(seed=11)
        rng = np.random.default_rng(11)
        secs = timed(lambda: vec.step(vec.sample_actions(rng)), max(steps // args.envs, 4))
        rate = max(steps // args.envs, 4) * args.envs * agents / secs
        print(f"panofleet VectorEnv({args.envs}) {agents} {size} {density} {rate:.4e}", flush=True)


if __name__ == "__main__":
    main()
