"""The compiled environments: single and vector, against Gymnasium's own vectoriser and a numpy replay.

Three oracles: Gymnasium's ``SyncVectorEnv`` over fmdp's single environments (Gymnasium's
implementation of next-step autoreset and per-copy seeding), the single environment itself (copy i
of a vector environment seeded s is the single one seeded s + i), and a replay of a single
environment's episode in numpy from the same uniforms: the initial state from the declared initial
tables, each next state by :meth:`CompiledModel._sample_chunk` (the reference sampler), the roles by
the documented draw, rewards, terminals and ψ by the model's own methods.
"""

import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.wrappers.vector import RecordEpisodeStatistics

import domains  # noqa: F401  (registers the fmdp/... ids)
import fmdp
from domains.deictic_game.env import DeicticGameEnv
from fmdp.compile.jit import FastRandom
from fmdp.env.environment import GENERIC_ID, FactoredMDPEnv
from fmdp.env.registration import fmdp_ids
from fmdp.env.vector import FactoredMDPVectorEnv

from test_generic_env import ADMISSIBLE
from helpers import DATA


@pytest.fixture
def door(tmp_path):
    path = tmp_path / "door.toml"
    path.write_text(ADMISSIBLE)
    return str(path)


def _kwargs(env_id):
    return {"domain": "sysadmin", "n": 4} if env_id == GENERIC_ID else {}


@pytest.mark.parametrize("env_id", fmdp_ids())
def test_make_vec_gives_the_native_vector_environment_for_every_id(env_id):
    env = gymnasium.make_vec(env_id, num_envs=3, vectorization_mode="vector_entry_point", **_kwargs(env_id))
    assert isinstance(env, FactoredMDPVectorEnv) and env.metadata["autoreset_mode"] == gymnasium.vector.AutoresetMode.NEXT_STEP
    obs, info = env.reset(seed=0)
    assert obs.shape == (3, *env.single_observation_space.shape) and obs in env.observation_space
    single = gymnasium.make(env_id, **_kwargs(env_id))
    assert env.single_observation_space == single.observation_space and env.single_action_space == single.action_space
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    assert obs in env.observation_space and reward.shape == terminated.shape == truncated.shape == (3,)
    assert info["action_mask"].shape == (3, single.action_space.n) and info["_action_mask"].all()


def _trace(env, actions):
    """Every output of a vector environment under ``actions`` (steps, copies)."""
    out = [env.reset(seed=11)]
    out += [env.step(a) for a in actions]
    return out


def _same(ours, theirs):
    assert len(ours) == len(theirs)
    for t, (a, b) in enumerate(zip(ours, theirs)):
        for x, y in zip(a[:-1], b[:-1]):  # observations, rewards, flags
            np.testing.assert_array_equal(np.asarray(x), np.asarray(y), err_msg=f"step {t}")
        np.testing.assert_array_equal(a[-1]["action_mask"], b[-1]["action_mask"], err_msg=f"step {t}")


CASES = [
    ("door", lambda door: (GENERIC_ID, {"domain": door})),  # ψ, a terminal state, forbidden actions stepped
    ("tiny_rddl", lambda door: (GENERIC_ID, {"domain": str(DATA / "tiny_rddl.spudd")})),  # truncation at horizon 5
    ("sysadmin", lambda door: ("fmdp/sysadmin-v0", {"n": 5, "horizon": 20})),
    ("SysAdmin2011", lambda door: (GENERIC_ID, {"domain": "rddl:SysAdmin_MDP_ippc2011/1"})),  # an RDDL problem, horizon 40
    ("TSP_or", lambda door: (GENERIC_ID, {"domain": "rddl:TSP_or/0"})),  # an RDDL problem whose preconditions forbid actions
    ("game", lambda door: ("fmdp/DeicticGame-v0", {"STEP_LIMIT": 25, "ROLE_BLOCK": 2})),  # short episodes: roles redrawn often
]


@pytest.mark.parametrize("name, case", CASES, ids=[c[0] for c in CASES])
def test_the_vector_environment_equals_gymnasiums_sync_vector_env_of_single_ones(door, name, case):
    env_id, kwargs = case(door)
    n = 5
    native = gymnasium.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", **kwargs)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the checker's notes on the first step of each single environment
        sync = gymnasium.make_vec(env_id, num_envs=n, vectorization_mode="sync", **kwargs)
    actions = np.random.default_rng(3).integers(0, native.single_action_space.n, size=(150, n))
    ours, theirs = _trace(native, actions), _trace(sync, actions)
    _same(ours, theirs)
    ends = sum(int((o[2] | o[3]).sum()) for o in ours[1:])
    assert ends > 0  # the comparison went through autoresets


def test_copy_i_is_the_single_environment_seeded_seed_plus_i(door):
    n, steps = 4, 60
    vector = FactoredMDPVectorEnv(n, "sysadmin", n=6, horizon=15)
    actions = np.random.default_rng(0).integers(0, vector.single_action_space.n, size=(steps, n))
    obs, _ = vector.reset(seed=40)
    states = [obs]
    for a in actions:
        states.append(vector.step(a)[0])
    states = np.array(states)
    for i in range(n):
        single = FactoredMDPEnv("sysadmin", n=6, horizon=15)
        obs, _ = single.reset(seed=40 + i)
        seen, done = [obs], False
        for a in actions[:, i]:
            if done:  # the vector copy reset on this step and ignored its action
                obs, _ = single.reset()
                done = False
            else:
                obs, _, terminated, truncated, _ = single.step(int(a))
                done = terminated or truncated
            seen.append(obs)
        np.testing.assert_array_equal(states[:, i], np.array(seen), err_msg=f"copy {i}")


class _Scripted:
    """A generator stand-in for the reference sampler: ``random(1)`` is the next uniform of the stream."""

    def __init__(self, stream: FastRandom) -> None:
        self.stream = stream

    def random(self, n):
        return self.stream.uniforms(n)


def _initial(mdp, stream: FastRandom) -> np.ndarray:
    """The initial state from the declared factor tables, one uniform per factor."""
    state = np.zeros(len(mdp.space), dtype=np.int64)
    for factor in mdp.initial:
        table = factor.table.reshape(-1)
        u = stream.uniforms(1)[0]
        flat = min(int(np.searchsorted(np.cumsum(table), u, side="right")), int(np.flatnonzero(table > 0).max()))
        state[list(factor.scope)] = np.unravel_index(flat, factor.table.shape)
    return state


def _roles(stream: FastRandom, n: int) -> np.ndarray:
    """The documented draw: the delayer's slot uniformly among n, the retriever's among the n - 1 left."""
    order = np.full(n, -1)
    for role in range(2):
        free = np.flatnonzero(order < 0)
        order[free[int(stream.uniforms(1)[0] * len(free))]] = role
    order[order < 0] = np.arange(2, n)
    return order


def _replay(mdp, seed, actions, horizon, objects=None, block=1):
    """(observation, reward, terminated, truncated, invalid) per step of a single environment, in numpy."""
    stream = FastRandom(gymnasium.utils.seeding.np_random(seed)[0])
    model, rng = mdp.compiled[0], _Scripted(stream)
    order, episode, out = None, 0, []

    def shown(state):
        if objects is None:
            return state
        obs = state.copy()
        for k in range(len(objects)):
            obs[objects[k]] = state[objects[order[k]]]
        return obs

    def begin():
        nonlocal order, episode
        if objects is not None and episode % block == 0:
            order = _roles(stream, len(objects))
        episode += 1
        return _initial(mdp, stream)

    state, t = begin(), 0
    out.append(shown(state))
    for a in actions:
        if not mdp.is_admissible(state, int(a)):
            t += 1
            out.append((shown(state), 0.0, False, horizon is not None and t >= horizon, True))
        else:
            nxt = model._sample_chunk(state[None], int(a), rng)[0]
            reward = mdp.reward(state, int(a), nxt)
            state, t = nxt, t + 1
            terminated = mdp.is_terminal(state)
            out.append((shown(state), reward, terminated, not terminated and horizon is not None and t >= horizon, False))
        if out[-1][2] or out[-1][3]:
            state, t = begin(), 0
            out.append(shown(state))
    return out


def _run(env, seed, actions):
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for a in actions:
        obs, reward, terminated, truncated, info = env.step(int(a))
        out.append((obs, reward, terminated, truncated, info.get("invalid_action", False)))
        if terminated or truncated:
            out.append(env.reset()[0])
    return out


def _assert_replayed(ours, reference):
    assert len(ours) == len(reference)
    for t, (a, b) in enumerate(zip(ours, reference)):
        if isinstance(b, tuple):
            np.testing.assert_array_equal(a[0], b[0], err_msg=f"step {t}")
            assert a[1] == pytest.approx(b[1], abs=1e-12) and a[2:] == b[2:], f"step {t}: {a[1:]} != {b[1:]}"
        else:
            np.testing.assert_array_equal(a, b, err_msg=f"reset at {t}")


@pytest.mark.parametrize("name", ["door", "coffee_robot", "sysadmin"])
def test_the_single_environment_replays_in_numpy_from_the_same_uniforms(door, name):
    domain = {"door": door, "coffee_robot": "coffee_robot", "sysadmin": "sysadmin"}[name]
    env = FactoredMDPEnv(domain, horizon=12)
    actions = np.random.default_rng(5).integers(0, env.action_space.n, size=300)
    reference = _replay(env.mdp, 8, actions, horizon=12)
    ours = _run(env, 8, actions)
    _assert_replayed(ours, reference)
    if name == "door":
        assert any(isinstance(r, tuple) and r[4] for r in reference)  # forbidden actions were replayed too


def test_the_game_replays_in_numpy_roles_included():
    env = DeicticGameEnv(STEP_LIMIT=30, ROLE_BLOCK=3)
    actions = np.random.default_rng(6).integers(0, 4, size=400)
    names = env.world.space.names
    objects = [np.array([names.index(f"x{k}"), names.index(f"y{k}")]) for k in range(1, env.n_adversaries + 1)]
    reference = _replay(env.world, 2, actions, horizon=30, objects=objects, block=3)
    _assert_replayed(_run(env, 2, actions), reference)


def test_next_step_autoreset_ignores_the_action_and_returns_the_first_observation(door):
    env = FactoredMDPVectorEnv(2, door)
    env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(np.array([0, 1]))  # copy 0 opens the door (terminal); copy 1 walks into it
    assert terminated.tolist() == [True, False] and info["invalid_action"].tolist() == [False, True]
    obs, reward, terminated, truncated, info = env.step(np.array([0, 0]))
    assert obs[0].tolist() == [0] and reward[0] == 0.0 and not terminated[0] and not truncated[0]  # reset: the door closed again
    assert obs[1].tolist() == [1] and terminated[1]  # copy 1 only now opened it
    assert info["action_mask"].tolist() == [[1, 0], [1, 1]]


def test_seeds_lists_and_reset_masks(door):
    env = FactoredMDPVectorEnv(3, "sysadmin", n=5)
    a, _ = env.reset(seed=[7, 8, 9])
    b, _ = env.reset(seed=7)
    np.testing.assert_array_equal(a, b)
    env.step(np.zeros(3, dtype=np.int64))
    before = env._copies.state.copy()
    env.reset(options={"reset_mask": np.array([False, True, False])})
    after = env._copies.state
    np.testing.assert_array_equal(before[[0, 2]], after[[0, 2]])
    assert env._copies.t.tolist() == [1, 0, 1]
    with pytest.raises(fmdp.DomainError, match="seed: expected an int, None, or a list of 3 seeds"):
        env.reset(seed=[1, 2])


def test_raise_refuses_before_any_copy_moves(door):
    env = FactoredMDPVectorEnv(2, door, invalid_action="raise")
    obs, _ = env.reset(seed=0)
    with pytest.raises(fmdp.DomainError, match=r"actions: expected actions ψ admits .* found 'walk' in copy 1"):
        env.step(np.array([0, 1]))
    assert env._copies.t.tolist() == [0, 0] and env._copies.state.tolist() == obs.tolist()


def test_bad_arguments_are_refused_in_one_line(door):
    with pytest.raises(fmdp.DomainError, match="num_envs: expected a whole number of copies >= 1, found 0"):
        FactoredMDPVectorEnv(0, "sysadmin")
    env = FactoredMDPVectorEnv(2, door)
    env.reset(seed=0)
    with pytest.raises(fmdp.DomainError, match=r"actions: expected 2 integer actions, one per copy, found int64 of shape \(3,\)"):
        env.step(np.zeros(3, dtype=np.int64))
    with pytest.raises(fmdp.DomainError, match="actions: expected actions in 0..1 .* found 2 in copy 1"):
        env.step(np.array([0, 2]))
    with pytest.raises(fmdp.DomainError, match="horizon: expected a whole number of steps >= 1"):
        FactoredMDPEnv(door, horizon=0)


def test_gymnasiums_vector_wrappers_run_on_it():
    """RecordEpisodeStatistics reads the autoreset mode: with horizon 5 an episode ends every 6th step."""
    env = RecordEpisodeStatistics(
        gymnasium.make_vec(GENERIC_ID, num_envs=4, vectorization_mode="vector_entry_point", domain=str(DATA / "tiny_rddl.spudd"))
    )
    env.reset(seed=0)
    lengths = []
    for _ in range(100):
        *_, info = env.step(env.action_space.sample())
        if "_episode" in info:
            lengths += info["episode"]["l"][info["_episode"]].tolist()
    assert lengths == [5] * 4 * 16  # steps 5, 11, ..., 95


def test_info_mask_off_computes_the_mask_only_when_asked(door):
    env = FactoredMDPEnv(door, info_mask=False)
    _, info = env.reset(seed=0)
    assert info == {} and env.action_mask().tolist() == [1, 0]
    vector = FactoredMDPVectorEnv(2, door, info_mask=False)
    _, info = vector.reset(seed=0)
    assert "action_mask" not in info and vector.action_masks().tolist() == [[True, False], [True, False]]


def test_a_model_whose_actions_do_not_merge_is_refused_in_one_line():
    path = DATA / "cyclic_across_actions.toml"
    assert len(fmdp.load(path).compiled) == 2  # one network per action
    for make in (lambda: FactoredMDPEnv(path), lambda: FactoredMDPVectorEnv(2, path)):
        with pytest.raises(
            fmdp.DomainError, match=r"cyclic_across_actions.toml: environment: expected actions whose 2-TBNs merge into one network"
        ):
            make()


@pytest.mark.parametrize("name, invalid", [("door", "noop"), ("door", "penalty"), ("game", "penalty"), ("sysadmin", "noop")])
def test_the_many_copy_step_equals_the_one_copy_step_across_chunks(door, name, invalid):
    """The vector environment's chunked, node-by-node step (the generated many-copy step) leaves every
    copy as the one-copy step does — states, streams, rewards, flags, observations, masks — across
    several chunks and a partial one, with forbidden actions and "no joint action" among the actions."""
    from domains.deictic_game.env import game_world
    from fmdp.env.kernel import LANE_CHUNK, Engine

    if name == "game":
        mdp, objects, horizon = game_world({"STEP_LIMIT": 30, "ROLE_BLOCK": 2})
    else:
        mdp, objects, horizon = fmdp.load(door) if name == "door" else fmdp.make("sysadmin", n=5), None, 12
    n = 2 * LANE_CHUNK + 37
    kwargs = {"objects": objects} if objects is not None else {}
    lanes, one = (Engine(mdp, n, horizon, invalid, -2.5, generated=g, **kwargs) for g in (True, False))
    assert lanes._all is not lanes._steps and one._all is one._steps  # the many-copy step, against the one-copy one
    for engine in (lanes, one):
        for i in range(n):
            engine.seed(i, np.random.default_rng(100 + i))
            engine.reset(i)
    actions = np.random.default_rng(5).integers(0, len(mdp.actions) + 1, size=(60, n))  # n_actions: no joint action
    for t, a in enumerate(actions):
        assert lanes.step_all(a) == one.step_all(a) == -1
        for field in ("state", "rng", "t", "reward", "terminated", "truncated", "invalid", "mask", "order"):
            np.testing.assert_array_equal(getattr(lanes.copies, field), getattr(one.copies, field), err_msg=f"{field}, step {t}")
        np.testing.assert_array_equal(lanes.obs, one.obs, err_msg=f"observations, step {t}")
    assert lanes.copies.invalid.any() or name == "game" or not mdp.constrained_actions()


def test_the_returned_observations_are_the_callers_own(door):
    """Each step hands over its observation buffer and writes the next into a new one: what a caller
    holds is never written again, and a caller writing into it changes nothing in the environment."""
    env = FactoredMDPVectorEnv(6, door)
    first, _ = env.reset(seed=2)
    kept = first.copy()
    actions = np.random.default_rng(0).integers(0, env.single_action_space.n, size=(20, 6))
    seen = env.step(actions[0])[0]
    for a in actions[1:]:
        np.testing.assert_array_equal(first, kept)
        before = seen.copy()
        seen[:] = 99  # the caller's own array
        seen = env.step(a)[0]
        assert seen.max() < 99
    before = seen.copy()
    seen[:] = 99
    mask = np.array([True, False] * 3)
    again, _ = env.reset(options={"reset_mask": mask})
    np.testing.assert_array_equal(again[~mask], before[~mask])  # the copies not reset show their own state, not the caller's writes
