"""A random-policy episode on the engine's grid world (PettingZoo's parallel API).

python python/examples/random_episode.py [--agents 64] [--size 40] [--seed 1]
"""

import argparse

import numpy as np

import panofleet


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--agents", type=int, default=64)
    p.add_argument("--size", type=int, default=40)
    p.add_argument("--density", type=float, default=0.3)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--steps", type=int, default=256)
    args = p.parse_args()

    env = panofleet.ParallelEnv(num_agents=args.agents, size=args.size, density=args.density,
                                obs_radius=4, max_episode_steps=args.steps, seed=args.seed)
    observations, infos = env.reset(seed=args.seed)
    rng = np.random.default_rng(args.seed)
    collisions = 0
    while env.agents:
        actions = {agent: int(rng.integers(5)) for agent in env.agents}
        observations, rewards, terminations, truncations, infos = env.step(actions)
        collisions += sum(info["collided"] for info in infos.values())
    s = env.summary()
    print(f"{s['agents']} agents, {s['steps']} steps: {s['agents_at_goal']} on their goals, "
          f"{collisions} moves reverted, solved: {s['solved']}")


if __name__ == "__main__":
    main()
