"""The environments: PettingZoo's and Gymnasium's own API checks, determinism, the engine's
rules seen from Python, lifelong goals, POGEMA's layout and errors as exceptions."""

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import parallel_api_test

import panofleet

TINY = ["....", "....", "....", "...."]
"""A 4 × 4 room: a 3 × 3 window (obs_radius 1) must be smaller than the map."""

POGEMA_64 = dict(num_agents=64, size=40, density=0.3, obs_radius=4, max_episode_steps=64, seed=3)


def test_parallel_api_test_passes():
    parallel_api_test(panofleet.ParallelEnv(**POGEMA_64), num_cycles=100)


def test_parallel_api_test_passes_on_a_scene_file(root):
    parallel_api_test(panofleet.ParallelEnv(root / "scenes/quickstart.ron"), num_cycles=50)


def test_gymnasium_check_env_passes():
    env = panofleet.FleetGymEnv(num_agents=8, size=16, density=0.2, obs_radius=2, max_episode_steps=32)
    check_env(env, skip_render_check=True)


def test_observations_have_the_dcc_and_pogema_shapes():
    env = panofleet.ParallelEnv(**POGEMA_64)
    obs, _ = env.reset(seed=1)
    assert len(obs) == 64
    assert obs["agent_0"].shape == (6, 9, 9) and obs["agent_0"].dtype == np.uint8
    assert env.observation_space("agent_0").contains(obs["agent_0"])
    pz = panofleet.ParallelEnv(observation="pogema", **POGEMA_64)
    o, _ = pz.reset(seed=1)
    assert o["agent_5"].shape == (3, 9, 9) and o["agent_5"].dtype == np.float32
    # The agents plane holds the observer at the centre; the target plane one marked cell.
    assert all(o[a][1, 4, 4] == 1.0 for a in pz.agents)
    assert all(o[a][2].sum() == 1.0 for a in pz.agents)


def test_pogema_layout_marks_what_the_map_holds():
    env = panofleet.ParallelEnv(map=["....", ".#..", "....", "...."], agents_xy=[(0, 0)], targets_xy=[(2, 3)],
                                obs_radius=1, observation="pogema", max_episode_steps=8)
    o, _ = env.reset()
    w = o["agent_0"]
    # Outside the map reads as blocked (row above, column left), the wall at (1, 1).
    assert w[0].tolist() == [[1, 1, 1], [1, 0, 0], [1, 0, 1]]
    assert w[1, 1, 1] == 1.0 and w[1].sum() == 1.0
    # The target (2, 3) is off to the lower right: clamped to the window's corner.
    assert w[2, 2, 2] == 1.0


def test_dcc_planes_show_the_moves_towards_the_goal():
    env = panofleet.ParallelEnv(map=["....."] * 4, agents_xy=[(0, 0)], targets_xy=[(0, 4)],
                                obs_radius=1, max_episode_steps=8)
    o, _ = env.reset()
    w = o["agent_0"]
    centre = (1, 1)
    # Planes: 0 other agents, 1 obstacles, then closer moves up, down, left, right.
    assert [w[k][centre] for k in (2, 3, 4, 5)] == [0, 0, 0, 1]


def test_the_engine_rules_move_and_revert_agents():
    env = panofleet.ParallelEnv(map=TINY, agents_xy=[(0, 0), (0, 1)], targets_xy=[(0, 3), (0, 2)],
                                obs_radius=1, max_episode_steps=8)
    env.reset()
    # Agent 1 moves right; agent 0 follows into the vacated cell (allowed).
    _, _, _, _, infos = env.step({"agent_0": 3, "agent_1": 3})
    assert env.positions().tolist() == [[0, 1], [0, 2]]
    assert not infos["agent_0"]["collided"]
    # Agent 0 walks into agent 1, which stays: reverted, a collision.
    _, rewards, _, _, infos = env.step({"agent_0": 3, "agent_1": 4})
    assert env.positions().tolist() == [[0, 1], [0, 2]]
    assert infos["agent_0"]["collided"] and not infos["agent_1"]["collided"]
    assert infos["agent_1"]["on_goal"]


def test_an_episode_ends_for_all_agents_when_all_stand_on_their_goals():
    env = panofleet.ParallelEnv(map=TINY, agents_xy=[(0, 0)], targets_xy=[(0, 2)], obs_radius=1,
                                max_episode_steps=8)
    env.reset()
    _, _, term, trunc, _ = env.step({"agent_0": 3})
    assert not term["agent_0"] and env.agents
    _, rewards, term, trunc, _ = env.step({"agent_0": 3})
    assert term["agent_0"] and not trunc["agent_0"] and env.agents == []
    with pytest.raises(RuntimeError, match="reset"):
        env.step({"agent_0": 4})


def test_the_tick_budget_truncates():
    env = panofleet.ParallelEnv(map=TINY, agents_xy=[(0, 0)], targets_xy=[(0, 2)], obs_radius=1,
                                max_episode_steps=2)
    env.reset()
    env.step({"agent_0": 4})
    _, _, term, trunc, _ = env.step({"agent_0": 4})
    assert trunc["agent_0"] and not term["agent_0"]


def test_same_seed_same_arrays():
    def play(seed):
        env = panofleet.ParallelEnv(**POGEMA_64)
        obs, _ = env.reset(seed=seed)
        rng = np.random.default_rng(5)
        frames = [np.stack([obs[a] for a in env.possible_agents])]
        while env.agents:
            obs, r, *_ = env.step({a: int(rng.integers(5)) for a in env.agents})
            frames.append(np.stack([obs[a] for a in env.possible_agents]))
        return np.stack(frames), env.world_hash()

    a, ha = play(11)
    b, hb = play(11)
    c, hc = play(12)
    assert np.array_equal(a, b) and ha == hb
    assert ha != hc


def test_the_first_reset_plays_the_constructor_seed():
    a = panofleet.ParallelEnv(**POGEMA_64)
    a.reset()
    b = panofleet.ParallelEnv(**POGEMA_64)
    b.reset(seed=POGEMA_64["seed"])
    assert np.array_equal(a.positions(), b.positions()) and a.world_hash() == b.world_hash()


def test_reset_without_a_seed_counts_on_from_the_last():
    env = panofleet.ParallelEnv(**POGEMA_64)
    env.reset(seed=20)
    env.reset()
    after = env.positions().copy()
    env.reset(seed=21)
    assert np.array_equal(after, env.positions())


def test_vector_env_is_the_same_for_any_thread_count():
    def play(threads):
        v = panofleet.VectorEnv(4, threads=threads, **POGEMA_64)
        obs, _ = v.reset(seed=2)
        rng = np.random.default_rng(1)
        total = obs.astype(np.int64).sum()
        ended = 0
        for _ in range(80):
            obs, rewards, term, trunc, infos = v.step(v.sample_actions(rng))
            total += obs.astype(np.int64).sum() + int(rewards.sum() * 1000)
            ended += int(infos["episode"]["ended"].sum())
        return total, ended, v.world_hash()

    one, two = play(1), play(2)
    assert one == two
    assert one[1] == 4  # the 64-step budget ends every world once in 80 steps (autoreset)


def test_vector_env_stacks_arrays_and_resets_finished_worlds():
    v = panofleet.VectorEnv(3, map=TINY, agents_xy=[(0, 0)], targets_xy=[(0, 2)], obs_radius=1,
                            max_episode_steps=8)
    obs, _ = v.reset()
    assert obs.shape == (3, 1, 6, 3, 3)
    right = np.full((3, 1), 3, dtype=np.uint8)
    v.step(right)
    obs, rewards, term, trunc, infos = v.step(right)
    assert term.all() and infos["episode"]["ended"].all()
    assert infos["episode"]["length"].tolist() == [2, 2, 2]
    assert infos["episode"]["success_rate"].tolist() == [1.0, 1.0, 1.0]
    # Reset in the same step: the observation is the new episode's first (back at the start).
    assert not infos["on_goal"].any()
    with pytest.raises(ValueError, match=r"\(3, 1\)"):
        v.step(np.zeros((2, 1), dtype=np.uint8))


def test_lifelong_goals_are_handed_out_on_arrival():
    env = panofleet.ParallelEnv(size=12, density=0.1, num_agents=1, obs_radius=2, max_episode_steps=60,
                                on_target="restart", seed=4)
    obs, _ = env.reset()
    reached = 0
    goals = {tuple(env.goals()[0])}
    while env.agents:
        w = obs["agent_0"]
        # Follow the closer-move planes (up, down, left, right) at the centre.
        moves = [k for k in range(4) if w[2 + k][2, 2]]
        obs, _, term, trunc, infos = env.step({"agent_0": moves[0] if moves else 4})
        reached += infos["agent_0"]["reached"]
        goals.add(tuple(env.goals()[0]))
        assert not term["agent_0"]
    assert reached >= 3 and len(goals) >= reached
    assert env.summary()["steps"] == 60


def test_rendering_gives_a_picture_and_text():
    env = panofleet.ParallelEnv(render_mode="rgb_array", **POGEMA_64)
    env.reset()
    img = env.render()
    assert img.ndim == 3 and img.shape[2] == 3 and img.dtype == np.uint8
    text = panofleet.ParallelEnv(render_mode="ansi", map=TINY, agents_xy=[(0, 0)], targets_xy=[(0, 2)],
                                 obs_radius=1)
    text.reset()
    assert text.render() == "a.g.\n....\n....\n...."


def test_state_is_the_whole_grid():
    env = panofleet.ParallelEnv(map=["..#.", "....", "....", "...."], agents_xy=[(0, 0)], targets_xy=[(0, 1)],
                                obs_radius=1)
    env.reset()
    s = env.state()
    assert s.shape == (3, 4, 4)
    assert s[0, 0].tolist() == [0, 0, 1, 0] and s[1, 0].tolist() == [1, 0, 0, 0] and s[2, 0].tolist() == [0, 1, 0, 0]
    assert s[:, 1:].sum() == 0
    assert env.state_space.contains(s)


def test_bad_input_raises_clear_exceptions():
    with pytest.raises(panofleet.SceneError, match=r"1:\d+"):
        panofleet.ParallelEnv(text="Scene(map: Ascii([\"..\"]), policy: Pibt(), fov: 4)")
    with pytest.raises(ValueError, match="finish"):
        panofleet.ParallelEnv(num_agents=2, on_target="finish")
    with pytest.raises(ValueError, match="collision_system"):
        panofleet.ParallelEnv(num_agents=2, collision_system="soft")
    env = panofleet.ParallelEnv(map=TINY, agents_xy=[(0, 0)], targets_xy=[(0, 2)], obs_radius=1)
    env.reset()
    with pytest.raises(ValueError, match="0 up"):
        env.step({"agent_0": 7})
    with pytest.raises(KeyError, match="agent_0"):
        env.step({"agent_9": 1})
    with pytest.raises(ValueError, match="obs_radius=4"):
        panofleet.ParallelEnv(num_agents=2, size=8, obs_radius=4)
    with pytest.raises(ValueError, match="observation"):
        panofleet.ParallelEnv(num_agents=2, size=8, obs_radius=1, observation="rgb")
    with pytest.raises(panofleet.SceneError):
        panofleet.ParallelEnv("no/such/scene.ron")


def test_a_pogema_script_runs_after_its_import_line_changes():
    # POGEMA's README loop, with `from pogema import pogema_v0, GridConfig` changed.
    from panofleet import GridConfig, pogema_v0

    env = pogema_v0(grid_config=GridConfig(num_agents=64, size=40, density=0.3, obs_radius=4, seed=1,
                                           max_episode_steps=64))
    obs, info = env.reset()
    assert len(obs) == 64 and obs[0].shape == (3, 9, 9)
    while True:
        obs, reward, terminated, truncated, info = env.step(env.sample_actions())
        if all(terminated) or all(truncated):
            break
    assert len(reward) == 64 and all(truncated)
    pz = pogema_v0(grid_config=GridConfig(num_agents=8, size=16, obs_radius=4, integration="PettingZoo"))
    obs, _ = pz.reset(seed=0)
    assert obs["agent_0"].shape == (3, 9, 9)
