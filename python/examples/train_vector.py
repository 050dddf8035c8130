"""A training-loop skeleton on the vector environment: a tiny linear softmax policy over each
agent's observation planes, trained with REINFORCE on the per-agent returns, NumPy only
(swap in PyTorch where the comment says). It shows the loop's shapes, not a tuned learner:
the mean reward rises from the random policy's (about −1 a step) to about −0.08 within some
20 iterations as the policy learns to stop walking into walls and robots (a reverted move
costs 5); reaching goals takes a real learner (`panofleet train` trains the DCC network,
docs/training.md).

python python/examples/train_vector.py [--envs 16] [--iterations 30]
"""

import argparse
import time

import numpy as np

import panofleet


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--envs", type=int, default=16)
    p.add_argument("--agents", type=int, default=8)
    p.add_argument("--size", type=int, default=12)
    p.add_argument("--iterations", type=int, default=30)
    p.add_argument("--horizon", type=int, default=32)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args()

    env = panofleet.VectorEnv(args.envs, num_agents=args.agents, size=args.size, density=0.1,
                              obs_radius=2, max_episode_steps=args.horizon, threads=args.threads)
    rng = np.random.default_rng(args.seed)
    obs, _ = env.reset(seed=args.seed)
    features = int(np.prod(env.observation_shape))
    weights = np.zeros((features + 1, 5))  # a PyTorch user puts a torch.nn.Module here
    learning_rate = 0.5
    started = time.perf_counter()
    for it in range(args.iterations):
        grads = np.zeros_like(weights)
        successes, episodes = 0.0, 0
        batch = []
        for _ in range(args.horizon):
            x = obs.reshape(args.envs * args.agents, features).astype(np.float32)
            x = np.concatenate([x, np.ones((len(x), 1), np.float32)], axis=1)
            logits = x @ weights
            prob = np.exp(logits - logits.max(axis=1, keepdims=True))
            prob /= prob.sum(axis=1, keepdims=True)
            actions = (prob.cumsum(axis=1) > rng.random((len(x), 1))).argmax(axis=1)
            obs, rewards, term, trunc, infos = env.step(actions.reshape(args.envs, args.agents))
            # The engine's rewards (thesis Table 2.1: −0.075 a move, −5 a collision, +3 for the
            # whole fleet finishing) plus a shaping bonus for standing on one's own goal.
            shaped = rewards + 0.5 * infos["on_goal"]
            batch.append((x, prob, actions, shaped.reshape(-1)))
            ep = infos["episode"]
            successes += float(ep["success_rate"][ep["ended"]].sum())
            episodes += int(ep["ended"].sum())
        # Returns-to-go per agent, then the policy gradient of log pi(a|x) × advantage.
        ret = np.zeros(args.envs * args.agents)
        returns = []
        for x, prob, actions, r in reversed(batch):
            ret = r + 0.9 * ret
            returns.append(ret.copy())
        returns.reverse()
        # Advantages normalised over the batch (the mean is the baseline).
        flat = np.concatenate(returns)
        mean, std = flat.mean(), flat.std() + 1e-6
        for (x, prob, actions, _), g in zip(batch, returns):
            onehot = np.eye(5)[actions]
            grads += x.T @ ((onehot - prob) * ((g - mean) / std)[:, None])
        weights += learning_rate * grads / (args.horizon * len(x))
        rate = successes / max(episodes, 1)
        mean_reward = float(np.mean([b[3] for b in batch]))
        print(f"iteration {it + 1:3d}: mean shaped reward {mean_reward:+.3f}, "
              f"{episodes} episodes ended, mean success rate {rate:.3f}")
    steps = args.iterations * args.horizon * args.envs * args.agents
    print(f"{steps} agent-steps in {time.perf_counter() - started:.1f} s (learning included)")


if __name__ == "__main__":
    main()
