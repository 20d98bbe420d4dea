"""The Gymnasium and PettingZoo environments (quadformation.envs), checked by the
ecosystem's own checkers and against the project's own flights, bit for bit."""

import dataclasses
import warnings

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

from gymnasium.utils.env_checker import check_env  # noqa: E402

import quadformation.envs  # noqa: E402,F401  (registers quadformation/Formation-v0)
from quadformation.envs.single import FormationEnv  # noqa: E402
from quadformation.errors import ScenarioError  # noqa: E402
from quadformation.results import ARRAYS  # noqa: E402
from quadformation.scenario import load_scenario  # noqa: E402
from quadformation.sim import simulate  # noqa: E402

SHORT = ["sim.duration=0.2", "sim.final_window=0.1"]  # 50 control updates


def fly(env, actions=None, *, seed=None, options=None):
    """Reset and step to the end; (observations, rewards, last info)."""
    obs, _ = env.reset(seed=seed, options=options)
    seen, rewards = [obs], []
    k = 0
    while True:
        a = np.zeros(env.action_space.shape) if actions is None else actions[k]
        obs, r, term, trunc, info = env.step(a)
        seen.append(obs)
        rewards.append(r)
        k += 1
        if term or trunc:
            return np.array(seen), np.array(rewards), info


def assert_same_flight(a, b):
    for name in ARRAYS:
        x, y = getattr(a, name), getattr(b, name)
        if x is None or y is None:
            assert x is None and y is None, name
        else:
            assert x.shape == y.shape and np.array_equal(x, y), name


@pytest.mark.parametrize("mode", ["reference",
                                  *(pytest.param(m, marks=pytest.mark.slow)
                                    for m in ("thrust_torque", "rotor_speeds", "attitude"))])
def test_check_env_passes(mode):
    env = FormationEnv("gusty", overrides=SHORT, action_mode=mode)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*infinity.*")  # unbounded observations
        check_env(env, skip_render_check=True)


def test_registered_and_made_by_id():
    env = gym.make("quadformation/Formation-v0", scenario="x", overrides=SHORT)
    obs, info = env.reset(seed=3)
    assert obs.shape == env.observation_space.shape == (3, 14 + 3 * 2 + 3)  # relative
    assert env.action_space.shape == (3, 3)
    assert info["seed"] == 3
    full = gym.make("quadformation/Formation-v0", scenario="x", overrides=SHORT,
                    observation="full")
    assert full.reset(seed=3)[0].shape == full.observation_space.shape == (3, 53)
    absolute = FormationEnv("x", overrides=SHORT, absolute=True)
    assert absolute.observation_space.shape == (3, 29)


@pytest.mark.parametrize("name", [pytest.param("x", marks=pytest.mark.slow), "gusty"])
def test_zero_reference_action_flies_the_run_bit_for_bit(name):
    """Every array of the episode's result equals `simulate` of the same scenario, every
    drone at every control update (gusty: wind, sensors, links, motors)."""
    env = FormationEnv(name, overrides=SHORT)
    _, _, info = fly(env)
    assert info["status"] == "completed"
    assert_same_flight(env.unwrapped.result(), simulate(load_scenario(name, SHORT),
                                                        progress=False))


def test_nonzero_reference_action_moves_the_followers():
    env = FormationEnv("x", overrides=SHORT)
    a = np.zeros((50,) + env.action_space.shape)
    a[:, 0, 0] = 1.0  # follower 1's reference 0.5 m further along x
    fly(env, a)
    res = env.unwrapped.result()
    base = simulate(load_scenario("x", SHORT), progress=False)
    assert np.array_equal(res.state[:, 0], base.state[:, 0])  # the leader does not see it
    assert res.state[-1, 1, 6] > base.state[-1, 1, 6] + 1e-3
    assert np.allclose(res.ref[:-1, 1, 6] - base.ref[:-1, 1, 6], 0.5, atol=0.1)


def test_seeded_episode_reruns_bit_for_bit_and_seeds_differ():
    env = FormationEnv("gusty", overrides=SHORT, action_mode="attitude")
    acts = np.random.default_rng(0).uniform(-0.2, 0.2, (50,) + env.action_space.shape)
    o1, r1, _ = fly(env, acts, seed=11)
    res1 = env.unwrapped.result()
    o2, r2, _ = fly(env, acts, seed=11)
    assert np.array_equal(o1, o2) and np.array_equal(r1, r2)
    assert_same_flight(res1, env.unwrapped.result())
    assert res1.scenario.seed == 11
    o3, _, _ = fly(env, acts, seed=12)
    assert not np.array_equal(o1, o3)  # another seed: other wind, noise, losses


def test_options_override_scenario_keys_and_unknown_keys_are_refused():
    env = FormationEnv("x", overrides=SHORT)
    env.reset(options={"wind.mean": [3.0, 0.0, 0.0], "aero.body_drag": True})
    assert env.unwrapped.scenario.wind.mean == [3.0, 0.0, 0.0]
    with pytest.raises(ScenarioError, match=r"unknown key.*accepted:.*mean"):
        env.reset(options={"wind.meen": [1.0, 0.0, 0.0]})
    with pytest.raises(ScenarioError, match="quadrotor.mass"):
        env.reset(options={"quadrotor.mass": -1.0})
    with pytest.raises(ValueError, match="followers"):
        env.reset(options={"formation.followers": [[0.5, -1.4, 2.0], [0.1, 1.2, 2.0]]})
    with pytest.raises(TypeError, match="accepted: scenario, overrides"):
        FormationEnv("x", overides=SHORT)
    with pytest.raises(ValueError, match="accepted: thrust_torque"):
        FormationEnv("x", action_mode="velocity")


def test_nested_options_are_dotted_keys_and_change_only_those():
    env = FormationEnv("x", overrides=SHORT)
    env.reset(seed=1, options={"control": {"law": "lqr"}, "wind": {"mean": [1.0, 0.0, 0.0]}})
    nested = env.unwrapped.scenario
    env.reset(seed=1, options={"control.law": "lqr", "wind.mean": [1.0, 0.0, 0.0]})
    dotted = env.unwrapped.scenario
    x = load_scenario("x", SHORT)
    assert nested.control.law == "lqr" and nested.wind.mean == [1.0, 0.0, 0.0]
    assert nested.resolved() == dotted.resolved()
    # the rest of [control] and [wind] as the scenario has them (not replaced tables)
    assert dataclasses.replace(nested.control, law="pdc") == x.control
    assert dataclasses.replace(nested.wind, mean=x.wind.mean) == x.wind
    with pytest.raises(ScenarioError, match=r"reset options control.law: \[control\] law = "
                                            r"'nope': accepted values are 'pdc'"):
        env.reset(options={"control": {"law": "nope"}})
    with pytest.raises(ValueError, match=r"control = \{\} names no key of \[control\]"):
        env.reset(options={"control": {}})
    with pytest.raises(ValueError, match="not a TOML value"):
        env.reset(options={"wind.mean": None})


def test_a_failed_block_leaves_the_generators_as_they_were():
    import copy

    from quadformation.envs.episode import draws_undone_if_raising

    class Env:
        _np_random, _np_random_seed = np.random.default_rng(1), 1

    env, worlds = Env(), [np.random.default_rng(2), None]
    twin_env, twin = copy.deepcopy(env._np_random), copy.deepcopy(worlds)
    with pytest.raises(RuntimeError):
        with draws_undone_if_raising(env, worlds):
            worlds[0].spawn(1)  # advances the seed sequence, not the generator's state
            worlds[0].random(), env._np_random.random()
            env._np_random, env._np_random_seed = np.random.default_rng(9), 9
            worlds[1] = np.random.default_rng(3)
            raise RuntimeError
    assert env._np_random_seed == 1 and worlds[1] is None
    assert env._np_random.random() == twin_env.random()
    assert worlds[0].spawn(1)[0].random() == twin[0].spawn(1)[0].random()
    assert worlds[0].random() == twin[0].random()


def test_vector_worlds_options_are_told_apart_at_full_precision():
    from quadformation.envs.vector import FormationVectorEnv

    venv = FormationVectorEnv(2, "x", overrides=SHORT)
    with np.printoptions(precision=2):  # repr would print both as 1.
        venv.reset(options=[{"wind.mean": np.array([1.001, 0.0, 0.0])},
                            {"wind.mean": np.array([1.004, 0.0, 0.0])}])
    assert [venv.world_result(w).scenario.wind.mean[0] for w in range(2)] == [1.001, 1.004]


def test_only_the_options_own_keys_are_named_as_options():
    from quadformation.envs.episode import _as_options

    # a key of the env's own overrides that starts like an option's stays --set
    assert _as_options("--set sensors.position_bias_std: x", ["sensors.position_bias"]) == (
        "--set sensors.position_bias_std: x")
    assert _as_options("--set sensors.position_bias: x", ["sensors.position_bias"]) == (
        "reset options sensors.position_bias: x")


def test_a_failed_reset_leaves_no_episode_to_step():
    import copy

    from quadformation.envs.parallel import FormationParallelEnv
    from quadformation.envs.vector import FormationVectorEnv

    env = FormationEnv("x", overrides=SHORT)
    first, _ = env.reset(seed=2)
    env.step(np.zeros(env.action_space.shape))
    with pytest.raises(ScenarioError, match="reset options sim.duration"):
        env.reset(options={"sim.duration": -1.0})
    for call in (lambda: env.step(np.zeros(env.action_space.shape)), env.result,
                 env.law_action):
        with pytest.raises(gym.error.ResetNeeded, match=r"the last reset\(\) raised"):
            call()
    # an unseeded reset that raises draws nothing from the env's generator: the next one
    # gets the seed it would have had
    env.reset(seed=7)
    expected = int(copy.deepcopy(env.np_random).integers(2**63))  # the next unseeded one's
    with pytest.raises(ScenarioError):
        env.reset(options={"sim.duration": -1.0})
    assert env.reset()[1]["seed"] == expected
    obs, _ = env.reset(seed=2)  # and a reset that succeeds starts over, as the first did
    assert np.array_equal(obs, first)
    env.step(np.zeros(env.action_space.shape))

    par = FormationParallelEnv("x", overrides=SHORT)
    par.reset(seed=2)
    with pytest.raises(ScenarioError):
        par.reset(options={"sim.duration": -1.0})
    with pytest.raises(gym.error.ResetNeeded, match=r"FormationParallelEnv.step\(\) with no "
                                                    r"live agent"):
        par.step({a: np.zeros(3) for a in par.possible_agents})
    with pytest.raises(TypeError, match=r"FormationParallelEnv: unknown argument\(s\) bogus"):
        FormationParallelEnv("x", bogus=1)

    venv = FormationVectorEnv(2, "x", overrides=SHORT)
    with pytest.raises(gym.error.ResetNeeded, match=r"world_result\(\) before reset"):
        venv.world_result(0)
    venv.reset(seed=2)
    with pytest.raises(ScenarioError, match=r"^world 1: reset options sim.duration"):
        venv.reset(options=[None, {"sim.duration": -1.0}])
    with pytest.raises(gym.error.ResetNeeded, match=r"the last reset\(\) raised"):
        venv.step(np.zeros(venv.action_space.shape))
    with pytest.raises(ValueError, match=r"^world 1: reset options: control = \{\}"):
        venv.reset(options=[None, {"control": {}}])
    with pytest.raises(ValueError, match="a world is a whole number from 0 to 1"):
        venv.world_result(2)
    venv.reset(seed=2)
    venv.step(np.zeros(venv.action_space.shape))
    # an error found after loading (the gains' check) names the world too
    with pytest.raises(ScenarioError, match=r"^world 1: .*reset options leader.yaw_deg"):
        venv.reset(options=[None, {"leader.yaw_deg": 150.0}])
    # a reset that raises (a negative seed: Gymnasium's own check) leaves no episode either
    env.reset(seed=2)
    with pytest.raises(Exception, match="Seed must be"):
        env.reset(seed=-1)
    with pytest.raises(gym.error.ResetNeeded):
        env.step(np.zeros(env.action_space.shape))


def test_a_failed_vector_reset_or_autoreset_draws_nothing_and_keeps_the_last_episodes():
    from quadformation.envs.vector import FormationVectorEnv

    fresh = FormationVectorEnv(2, "x", overrides=SHORT)
    expected = fresh.reset()[1]["seed"]  # the first episode: the scenario's seed + w
    venv = FormationVectorEnv(2, "x", overrides=SHORT)
    with pytest.raises(ScenarioError):
        venv.reset(options=[None, {"sim.duration": -1.0}])
    assert list(venv.reset()[1]["seed"]) == list(expected)

    calls = {"n": 0}

    def options(w, rng):  # world 1's second episode cannot be set up
        calls["n"] += 1
        return {"sim.duration": -1.0} if w == 1 else {"wind.mean": [float(rng.random()),
                                                                     0.0, 0.0]}
    venv = FormationVectorEnv(2, "x", overrides=SHORT, episode_options=options)
    venv.reset(seed=3)
    zero = np.zeros(venv.action_space.shape)
    done = np.zeros(2, dtype=bool)
    while not done.all():
        _, _, term, trunc, _ = venv.step(zero)
        done |= term | trunc
    before = [venv.world_result(w) for w in range(2)]
    rng_state = venv._rngs[0].bit_generator.state
    with pytest.raises(ScenarioError, match=r"^world 1: reset options sim.duration"):
        venv.step(zero)
    for w in range(2):  # every world's last episode as it was, world 0's included
        after = venv.world_result(w)
        assert after.status == before[w].status == "completed"
        assert after.scenario.seed == before[w].scenario.seed == 3 + w
        np.testing.assert_array_equal(after.state, before[w].state)
    assert venv._rngs[0].bit_generator.state == rng_state  # world 0 drew nothing
    with pytest.raises(gym.error.ResetNeeded, match="world 1's autoreset raised"):
        venv.step(zero)


def test_bad_actions_raise_naming_the_space_and_clipping_is_counted():
    env = FormationEnv("x", overrides=SHORT)
    with pytest.raises(gym.error.ResetNeeded):
        env.step(np.zeros((3, 3)))
    env.reset()
    for bad, what in [(np.zeros((3, 4)), "shape"), (np.zeros(9), "shape"),
                      (np.full((3, 3), np.nan), "finite"), (np.full((3, 3), np.inf), "finite"),
                      (np.array([["a"] * 3] * 3), "dtype"), (np.zeros((3, 3), bool), "dtype")]:
        with pytest.raises(ValueError, match=rf"Box\(-1.0, 1.0, \(3, 3\).*|{what}") as err:
            env.step(bad)
        assert "Box" in str(err.value) and what in str(err.value)
    a = np.zeros((3, 3))
    a[0] = [2.0, -3.0, 0.5]
    _, _, _, _, info = env.step(a)
    assert info["clipped"] == 2 and info["clipped_total"] == 2
    assert np.allclose(env.unwrapped.result().ref[0, 1, [6, 8]]
                       - simulate(load_scenario("x", SHORT), progress=False).ref[0, 1, [6, 8]],
                       [0.5, -0.5])


def test_a_policy_that_drops_the_followers_is_terminated_with_the_crash_penalty():
    """No thrust on the followers (thrust_torque -1): they fall from 2 m and the episode
    terminates when the first is below sim.min_altitude (about 0.63 s, 158 steps), with the
    crash penalty, instead of running on with the followers on the floor."""
    env = FormationEnv("x", overrides=["sim.duration=2", "sim.final_window=1"],
                       action_mode="thrust_torque")
    env.reset(seed=0)
    drop = np.zeros(env.action_space.shape)
    drop[:, 0] = -1.0
    for steps in range(1, 501):
        _, r, term, trunc, info = env.step(drop)
        if term or trunc:
            break
    assert term and not trunc and info["status"] == "diverged"
    assert 140 < steps < 175, steps
    assert "hit the ground" in env.unwrapped.result().message
    w = env.unwrapped.reward_weights  # the crash penalty, beyond every bounded term
    assert r <= w.slot + w.radius + w.neighbour - w.crash < 0


def test_step_after_termination_raises_until_reset():
    env = FormationEnv("x", overrides=SHORT, action_mode="thrust_torque")
    env.reset()
    full = np.ones(env.action_space.shape)
    full[:, 1] = 1.0  # full thrust and roll: the followers tilt beyond the limit
    for _ in range(50):
        _, r, term, trunc, info = env.step(full)
        if term:
            break
    assert term and not trunc and info["status"] == "diverged"
    w = env.unwrapped.reward_weights  # the crash penalty, beyond every bounded term
    assert r <= w.slot + w.radius + w.neighbour - w.crash < 0
    assert env.unwrapped.result().status == "diverged"
    with pytest.raises(gym.error.ResetNeeded, match="ended"):
        env.step(full)
    env.reset()
    env.step(np.zeros(env.action_space.shape))


def video_frame(res, options):
    """The last frame of the video of ``res`` as `quadformation render` draws it (the
    video renderer's frames of the run, its scene rebuilt at the videos' own size)."""
    from quadformation.rendering import iter_frames, saved_run_of

    run = saved_run_of(res)
    return list(iter_frames(run.scene, run.times, run.qpos, options=options,
                            annotation=run.annotation))[-1]


@pytest.mark.render
def test_render_is_the_videos_frame_of_the_episode_so_far():
    """At reset, mid-episode (status flying) and at the end (completed), the env's frame is
    the video renderer's frame of the episode's result at that time, to the pixel."""
    env = FormationEnv("gusty", overrides=SHORT, render_mode="rgb_array")
    env.reset(seed=2)
    first = env.render()
    assert first.shape == (480, 854, 3) and first.dtype == np.uint8 and first.std() > 0
    zero = np.zeros(env.action_space.shape)
    for _ in range(30):  # 0.12 s: the video's frame at 0.1 s
        env.step(zero)
    frame = env.render()
    res = env.result()
    assert res.status == "interrupted" and res.t[-1] == pytest.approx(0.12)
    options = env.render_options()
    assert (options.width, options.height) == (854, 480)
    assert options.camera == env.scenario.video.camera  # the scenario's [video], resized
    under_way = dataclasses.replace(res, status="flying", message="")
    assert np.array_equal(frame, video_frame(under_way, options))
    assert not np.array_equal(frame, first)
    while not env.step(zero)[3]:
        pass
    assert env.result().status == "completed"
    assert np.array_equal(env.render(), video_frame(env.result(), options))


@pytest.mark.render
def test_render_of_a_diverged_episode_is_the_videos_held_last_frame():
    env = FormationEnv("x", overrides=SHORT, action_mode="thrust_torque",
                       render_mode="rgb_array", render_size=(320, 180))
    env.reset()
    full = np.ones(env.action_space.shape)
    while not env.step(full)[2]:
        pass
    res = env.result()
    assert res.status == "diverged"
    frame = env.render()
    assert frame.shape == (180, 320, 3)
    assert np.array_equal(frame, video_frame(res, env.render_options()))


@pytest.mark.render
def test_render_check_env_and_render_size():
    env = gym.make("quadformation/Formation-v0", scenario="x", overrides=SHORT,
                   render_mode="rgb_array", render_size=(320, 180))
    env.reset()
    frame = env.render()
    assert frame.shape == (180, 320, 3)
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.std() > 0
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*infinity.*")
        check_env(env.unwrapped)
    env.close()
    for bad in ((321, 180), (320,), "big", (8, 8)):
        with pytest.raises(ValueError, match=r"render_size = .*accepted: \(width, height\)"):
            FormationEnv("x", overrides=SHORT, render_size=bad)


def test_render_fps_is_the_episodes_steps_per_simulated_second():
    """metadata["render_fps"] is 1 / dt of the env's steps, as a Gymnasium MuJoCo env's is,
    so a recorder that keeps a frame a step (RecordVideo) plays the episode at its own pace:
    per env and per episode (the options may set sim.control_rate); the PettingZoo env's is
    its single env's; the class's metadata is left alone."""
    from quadformation.envs.parallel import FormationParallelEnv

    env = FormationEnv("x", overrides=SHORT)
    for options, rate in ((None, 250), ({"sim.control_rate": 125}, 125), (None, 250)):
        _, first = env.reset(seed=1, options=options)
        dt = env.step(np.zeros(env.action_space.shape))[4]["t"] - first["t"]
        fps = env.metadata["render_fps"]
        assert type(fps) is int and fps == round(1 / dt) == rate
    assert FormationEnv("x", overrides=SHORT + ["sim.control_rate=100"]).metadata[
        "render_fps"] == 100
    par = FormationParallelEnv("x", overrides=SHORT + ["sim.control_rate=100"])
    assert par.metadata["render_fps"] == 100 and par.metadata["is_parallelizable"]
    par.reset(seed=1, options={"sim.control_rate": 200})
    assert par.metadata["render_fps"] == 200
    assert "render_fps" not in FormationEnv.metadata | FormationParallelEnv.metadata


def test_parallel_seed_test_passes_to_the_episodes_end():
    from pettingzoo.test import parallel_seed_test

    from quadformation.envs.parallel import FormationParallelEnv

    # gusty: wind, turbulence, sensor noise, link loss, all from the seed; 50 steps, so the
    # last step's infos (status, message, metrics) are compared too
    parallel_seed_test(lambda: FormationParallelEnv("gusty", overrides=SHORT,
                                                    action_mode="thrust_torque"), num_cycles=60)


def test_an_env_refuses_a_plain_python_law_when_it_is_made():
    from quadformation.envs.vector import FormationVectorEnv
    from quadformation.laws import HostLaw, Law, register, unregister

    class Hover(HostLaw):
        def update(self, t, x, ref, thrust_ff):
            return np.zeros((x.shape[0], 4))

    register(Law(name="hover_host", build=lambda sc: Hover()))
    try:
        for make in (lambda: FormationEnv("x", overrides=SHORT + ["control.law=hover_host"]),
                     lambda: FormationVectorEnv(2, "x", overrides=SHORT
                                                + ["control.law=hover_host"])):
            with pytest.raises(ScenarioError, match=r"control.law = 'hover_host' is a "
                                                    r"plain-Python law; an environment flies"):
                make()
        env = FormationEnv("x", overrides=SHORT)      # and at a reset that selects it,
        with pytest.raises(ScenarioError, match=r"x.toml with --set sim.duration, "  # named
                           r"sim.final_window, reset options control.law: control.law = "
                           r"'hover_host' is a plain-Python law"):      # as the reset's option
            env.reset(options={"control.law": "hover_host"})
    finally:
        unregister("hover_host")


def test_parallel_api_test_passes_and_rewards_are_per_agent():
    from pettingzoo.test import parallel_api_test

    from quadformation.envs.parallel import FormationParallelEnv

    # as its users call it: its placeholder reset(options={"options": 1}) is not a
    # scenario key, so the env warns and ignores it
    env = FormationParallelEnv("gusty", overrides=SHORT, action_mode="thrust_torque")
    with pytest.warns(UserWarning, match=r"reset options 'options': not scenario keys, "
                                         r"ignored .*tables and top-level keys: aero"):
        parallel_api_test(env, num_cycles=60)
    env = FormationParallelEnv("x", overrides=SHORT)
    # what looks like a scenario key is one, and refused with the accepted names
    with pytest.raises(ScenarioError, match=r"^reset options plant\.mas: .*did you mean 'mass'"):
        env.reset(options={"plant.mas": 1.2})
    with pytest.raises(ScenarioError, match=r"^reset options windd: unknown.*accepted"):
        env.reset(options={"windd": {"mean": [1.0, 0.0, 0.0]}})
    with pytest.raises(ScenarioError, match=r"reset options sim: .*table"):
        env.reset(options={"sim": 1})
    obs, infos = env.reset(seed=1)
    assert env.agents == ["follower_1", "follower_2", "follower_3"]
    assert obs["follower_2"].shape == env.observation_space("follower_2").shape == (23,)
    zero = {a: np.zeros(3) for a in env.agents}
    obs, rew, term, trunc, info = env.step(zero)
    assert len(set(rew.values())) == 3 and not any(term.values())
    # the agents' episode is the single env's, to the bit
    single = FormationEnv("x", overrides=SHORT)
    single.reset(seed=1)
    o1, r1, *_ = single.step(np.zeros((3, 3)))
    assert np.array_equal(np.stack(list(obs.values())), o1)
    assert np.mean(list(rew.values())) == pytest.approx(r1, rel=1e-12)
    with pytest.raises(ValueError, match="missing"):
        env.step({"follower_1": np.zeros(3)})


@pytest.mark.render
def test_parallel_env_renders_the_worlds_frame():
    from quadformation.envs.parallel import FormationParallelEnv

    par = FormationParallelEnv("x", overrides=SHORT, render_mode="rgb_array",
                               render_size=(320, 180))
    single = FormationEnv("x", overrides=SHORT, render_mode="rgb_array",
                          render_size=(320, 180))
    par.reset(seed=4)
    single.reset(seed=4)
    a = np.full((3, 3), 0.2)
    for _ in range(40):
        par.step({name: a[i] for i, name in enumerate(par.agents)})
        single.step(a)
    frame = par.render()
    assert frame.shape == (180, 320, 3) and frame.dtype == np.uint8
    assert np.array_equal(frame, single.render())
    assert np.array_equal(frame, video_frame(
        dataclasses.replace(par.result(), status="flying", message=""),
        single.render_options()))
    par.close()
    single.close()


def _lockstep(name, mode, options, steps, actions_of, *, K=3, seed=5, duration=0.1, **env):
    """Step a vector env of K worlds and K single envs with the batch settings, the same
    seeds, options and actions (next-step autoreset mirrored by hand); every
    observation, reward and flag must be equal, bit for bit."""
    from quadformation.envs.vector import BATCH_OVERRIDES

    short = [f"sim.duration={duration}", f"sim.final_window={duration}"]  # 250 steps/s
    venv = gym.make_vec("quadformation/Formation-v0", num_envs=K, scenario=name,
                        overrides=short, action_mode=mode, **env)
    singles = [FormationEnv(name, overrides=short + list(BATCH_OVERRIDES), action_mode=mode,
                            **env) for _ in range(K)]
    obs, info = venv.reset(seed=seed, options=options)
    assert np.array_equal(obs, np.stack([e.reset(seed=seed + i, options=options[i])[0]
                                         for i, e in enumerate(singles)]))
    done = [False] * K
    ends = []
    for step in range(steps):
        a = actions_of(step, venv.action_space)
        obs, r, term, trunc, _ = venv.step(a)
        for i, e in enumerate(singles):
            if done[i]:
                o, ri, ti, tri = e.reset()[0], 0.0, False, False
            else:
                o, ri, ti, tri, _ = e.step(a[i])
            done[i] = ti or tri
            if done[i]:
                ends.append((i, "terminated" if ti else "truncated"))
            assert np.array_equal(o, obs[i]), (step, i)
            assert (ri, ti, tri) == (r[i], term[i], trunc[i]), (step, i)
    return venv, singles, ends


@pytest.mark.slow
def test_vector_env_worlds_equal_single_envs_bit_for_bit():
    """Per-world options that change the drones (mass, inertia, arm, friction), the start,
    wind and links; random actions; two episodes each (next-step autoreset, the second
    episodes' seeds drawn from each world's generator)."""
    rng = np.random.default_rng(0)
    options = [{"plant.mass": 1.1, "plant.inertia": 1.3, "plant.arm_length": 0.9},
               {"plant.friction": 2.0, "aero.trans_friction": False,
                "leader.start": [0.0, 1.0, 2.5]},
               {"wind.mean": [2.0, 0.0, 0.0], "links.neighbour_delay": 0.02,
                "links.leader_loss": 0.2}]
    venv, singles, ends = _lockstep("gusty", "reference", options, 55,
                                    lambda k, space: rng.uniform(-0.3, 0.3, space.shape))
    assert sorted(ends) == [(w, "truncated") for w in range(3) for _ in range(2)]
    assert type(venv).__name__ == "FormationVectorEnv"
    assert venv.metadata["autoreset_mode"] == gym.vector.AutoresetMode.NEXT_STEP
    for w in range(3):
        assert np.array_equal(venv.world_result(w).state, singles[w].result().state)


@pytest.mark.parametrize("observation", ["relative", "full"])
def test_vector_env_worlds_equal_single_envs_at_a_policy_rate(observation):
    """policy_rate = 50 Hz (five control updates a step), gusty, random actions, through
    next-step autoresets: every observation, reward and flag a single env's, bit for bit."""
    rng = np.random.default_rng(1)
    venv, singles, ends = _lockstep("gusty", "reference", [None, {"wind.mean": [1.0, 0, 0]}],
                                    13, lambda k, space: rng.uniform(-0.5, 0.5, space.shape),
                                    K=2, policy_rate=50, observation=observation)
    assert sorted(ends) == [(w, "truncated") for w in range(2) for _ in range(2)]
    for w in range(2):
        assert np.array_equal(venv.world_result(w).state, singles[w].result().state)


@pytest.mark.slow
def test_vector_env_world_that_crashes_resets_alone():
    def actions(k, space):
        a = np.zeros(space.shape)
        a[1, :, 0] = a[1, :, 1] = 1.0  # world 1: full thrust and roll, it tilts over
        return a
    venv, singles, ends = _lockstep("x", "thrust_torque", [None] * 3, 55, actions,
                                    duration=0.2)
    assert (1, "terminated") in ends and (0, "truncated") in ends
    assert (0, "terminated") not in ends and (2, "terminated") not in ends


def test_vector_env_bad_input():
    venv = gym.make_vec("quadformation/Formation-v0", num_envs=2, scenario="x",
                        overrides=SHORT)
    with pytest.raises(gym.error.ResetNeeded):
        venv.step(np.zeros(venv.action_space.shape))
    venv.reset(seed=1)
    with pytest.raises(ValueError, match=r"shape \(3, 3\).*expected shape \(2, 3, 3\)"):
        venv.step(np.zeros((3, 3)))
    with pytest.raises(ValueError, match="structure"):
        venv.reset(options=[None, {"sim.control_rate": 500.0}])
    with pytest.raises(ValueError, match="list of 2"):
        venv.reset(options=[None])


@pytest.mark.parametrize("mode", ["thrust_torque", "rotor_speeds"])
def test_the_scenario_law_as_a_policy_flies_close_to_its_run(mode):
    """law_action() maps the law's commands into the mode's actions: flown through them, the
    episode stays within rounding of the law's own flight."""
    env = FormationEnv("x", overrides=SHORT, action_mode=mode)
    env.reset()
    while True:
        *_, term, trunc, info = env.step(env.unwrapped.law_action())
        if term or trunc:
            break
    res = env.unwrapped.result()
    base = simulate(load_scenario("x", SHORT), progress=False)
    assert info["clipped_total"] == 0
    assert np.abs(res.state[:, 1:] - base.state[:, 1:]).max() < 1e-8  # measured: 1e-10
    other = FormationEnv("x", overrides=SHORT)
    other.reset()
    with pytest.raises(ValueError, match="zero action is the law itself"):
        other.law_action()


def test_vector_env_episode_options_randomise_autoreset_worlds():
    def heavier(w, rng):
        return {"plant.mass": float(rng.uniform(1.0, 1.2))} if w == 1 else None

    venv = gym.make_vec("quadformation/Formation-v0", num_envs=2, scenario="x",
                        overrides=["sim.duration=0.02", "sim.final_window=0.02"],
                        episode_options=heavier)
    venv.reset(seed=3)
    for _ in range(6):  # 5 steps an episode, then the autoreset
        venv.step(np.zeros(venv.action_space.shape))
    masses = [venv.unwrapped.world_result(w).scenario.plant.mass for w in range(2)]
    assert masses[0] == 1.0 and 1.0 <= masses[1] <= 1.2 and masses[1] != 1.0
    with pytest.raises(TypeError, match="episode_options"):
        gym.make_vec("quadformation/Formation-v0", num_envs=2, episode_options={"a": 1})


def test_vector_env_stops_on_a_fatal_mujoco_warning_only():
    """The worlds share one MjData: a fatal MuJoCo warning (its own counters) stops the
    vector env until reset(); a harmless one does not."""
    import mujoco

    from quadformation.errors import DivergenceError

    venv = gym.make_vec("quadformation/Formation-v0", num_envs=2, scenario="x",
                        overrides=SHORT)
    venv.reset(seed=1)
    zero = np.zeros(venv.action_space.shape)
    venv.step(zero)
    data = venv.unwrapped._data
    data.warning[int(mujoco.mjtWarning.mjWARN_CONTACTFULL)].number = 1
    venv.step(zero)
    data.warning[int(mujoco.mjtWarning.mjWARN_BADQACC)].number = 1
    with pytest.raises(DivergenceError, match="mjWARN_BADQACC"):
        venv.step(zero)
    with pytest.raises(gym.error.ResetNeeded):
        venv.step(zero)
    venv.reset(seed=1)
    venv.step(zero)


def test_compiled_observations_and_rewards_give_numpys_bits():
    """observe.py's kernels give the bits of the NumPy expressions of its docstring: the
    norms summed x, y, z in that order, a NaN-propagating min, the mean of squares summed
    then divided (random states, one world with a NaN, followers 1 to 4)."""
    from quadformation.envs.observe import Observer, RewardWeights, Tasks, step_rewards
    from quadformation.layout import NX, POS

    rng = np.random.default_rng(7)
    for n in (1, 2, 3, 4):
        W, N, ob = 3, n + 1, Observer(n)
        own = rng.normal(size=(W, n, NX)) * 3
        rec = rng.normal(size=(W, n, N, NX)) * 3
        ref = rng.normal(size=(W, N, NX))
        x = rng.normal(size=(W, N, NX)) * 3
        rec[1, 0, -1, POS[1]] = x[1, -1, POS[2]] = np.nan
        radius, d = rng.uniform(1, 2, W), rng.uniform(1, 2, W)
        got = ob.observe(own, rec, ref, radius, d)
        c = NX * N
        lead = rec[:, :, 0] - own
        others = rec[:, np.arange(n)[:, None], ob.others] - own[:, :, None]
        assert np.array_equal(got[..., c], (np.linalg.norm(lead[..., POS], axis=-1)
                                            - radius[:, None]).astype(np.float32))
        near = (np.linalg.norm(others[..., POS], axis=-1).min(axis=-1) - d[:, None]
                if n > 1 else np.zeros((W, n)))
        assert np.array_equal(got[..., c + 1], near.astype(np.float32), equal_nan=True)
        assert np.array_equal(got[..., NX:2 * NX], lead.astype(np.float32))
        task = Tasks(shape=rng.normal(size=(W, n, 3)),
                     match=np.stack([rng.permutation(n) for _ in range(W)]))
        terms = ob.task_terms(x, task, radius, d)
        p = x[..., POS]
        r_err = np.abs(np.linalg.norm(p[:, 1:] - p[:, :1], axis=-1) - radius[:, None])
        assert np.array_equal(terms["radius_error"], r_err, equal_nan=True)
        if n > 1:
            dist = np.linalg.norm(p[:, 1:, None] - p[:, None, 1:], axis=-1)
            dist[:, np.arange(n), np.arange(n)] = np.inf
            n_err = np.abs(dist.min(axis=-1) - d[:, None])
            assert np.array_equal(terms["neighbour_error"], n_err, equal_nan=True)
            assert np.isnan(terms["neighbour_error"][1]).any()
        tilt = np.arccos(np.clip(np.cos(x[:, 1:, 0]) * np.cos(x[:, 1:, 2]), -1, 1))
        np.testing.assert_allclose(terms["tilt"], tilt, rtol=1e-15, atol=1e-15)
        for w_ in (0, 2):  # the slots: the best yaw of the shape about the leader
            v = task.shape[w_][task.match[w_]]
            h = p[w_, 1:] - p[w_, :1]

            def cost(yaw):
                c, s_ = np.cos(yaw), np.sin(yaw)
                turned = np.stack([c * v[:, 0] - s_ * v[:, 1], s_ * v[:, 0] + c * v[:, 1],
                                   v[:, 2]], axis=-1)
                return np.linalg.norm(h - turned, axis=-1)

            grid = np.linspace(-np.pi, np.pi, 20001)
            best = min(grid, key=lambda y: np.sum(cost(y) ** 2))
            np.testing.assert_allclose(terms["slot_error"][w_], cost(best), atol=1e-3)
            assert np.sum(terms["slot_error"][w_] ** 2) <= np.sum(cost(best) ** 2) + 1e-12
        a, term, w = rng.uniform(-1, 1, (W, n, 4)), np.array([False, True, False]), RewardWeights()
        close = np.nan_to_num(np.exp(-np.stack([terms["slot_error"] / w.slot_scale,
                                                terms["radius_error"] / w.radius_scale,
                                                terms["neighbour_error"] / w.neighbour_scale])),
                              nan=0.0)
        r = (w.slot * close[0] + w.radius * close[1] + w.neighbour * close[2]
             - w.effort * np.nan_to_num(terms["tilt"], nan=np.pi)
             - w.residual * np.mean(np.square(a), axis=-1))
        acc = np.zeros((W, n))
        ob.accumulate(terms, a, np.ones(W, dtype=bool), w, acc)
        ob.accumulate(terms, a, np.array([True, True, False]), w, acc)
        np.testing.assert_allclose(acc, r * np.array([2, 2, 1])[:, None], rtol=1e-14)
        got = step_rewards(acc, np.array([2, 2, 1]), term, w)
        np.testing.assert_allclose(got, r - w.crash * term[:, None], rtol=1e-14)
        assert (r <= w.slot + w.radius + w.neighbour).all()


def test_the_observation_at_truncation_shows_the_formations_references():
    """The final row has no physics: its action only shifts the references that the log
    keeps as flown. The observation returned with truncated=True is made, as every other,
    from the formation's references (the flown ones minus the final action's shift), not
    from the shifted ones (the vector env does the same: its lockstep test with single
    envs runs through truncations with non-zero actions)."""
    from quadformation.envs.actions import REFERENCE_SCALE
    from quadformation.layout import POS

    env = FormationEnv("x", overrides=SHORT, observation="full")  # it shows the references
    n = env.action_space.shape
    last = np.full(n, 0.8)
    seen, _, _ = fly(env, [np.full(n, 0.3)] * 49 + [last], seed=4)
    res = env.unwrapped.result()
    flown = res.ref[-1]
    formation = flown.copy()
    formation[1:, POS] -= REFERENCE_SCALE * last
    from quadformation.envs.episode import follower_observations

    u = env.unwrapped
    row = len(res.t) - 1
    links = u._run.tables.links if u._run.consts.links_on else None

    def observed(ref):
        return follower_observations(u.observer, res.state, links, row, ref, u._radius, u._d)

    np.testing.assert_allclose(seen[-1], observed(formation), rtol=0, atol=1e-6)
    assert np.abs(observed(flown) - seen[-1]).max() > 0.1


def test_a_policy_step_holds_its_action_over_the_control_updates_it_flies():
    """policy_rate = 50 Hz at the 250 Hz control rate: a step is five control updates of
    one action, the same flight as five 250 Hz steps of it, bit for bit; its reward is
    their rewards' mean; the observation reports the action held."""
    rng = np.random.default_rng(3)
    fast = FormationEnv("gusty", overrides=SHORT)
    slow = FormationEnv("gusty", overrides=SHORT, policy_rate=50)
    assert slow.metadata["render_fps"] == 50 and fast.metadata["render_fps"] == 250
    fast.reset(seed=2)
    slow.reset(seed=2)
    for step in range(10):
        a = rng.uniform(-0.5, 0.5, slow.action_space.shape)
        rewards = []
        for _ in range(5):
            _, r, term, trunc, _ = fast.step(a)
            rewards.append(fast.unwrapped.last_rewards)
        obs, r, t2, tr2, info = slow.step(a)
        assert (term, trunc) == (t2, tr2) == (False, step == 9)
        np.testing.assert_allclose(slow.unwrapped.last_rewards, np.mean(rewards, axis=0),
                                   rtol=1e-14)
        assert np.array_equal(obs[:, -3:], a.astype(np.float32))  # the last action
    assert_same_flight(slow.unwrapped.result(), fast.unwrapped.result())
    with pytest.raises(ValueError, match=r"policy_rate = 30 Hz does not divide "
                                         r"sim.control_rate = 250 Hz.*accepted.*125, 50, 25"):
        FormationEnv("x", overrides=SHORT, policy_rate=30)


def test_zero_reference_action_at_a_policy_rate_flies_the_run_bit_for_bit():
    env = FormationEnv("gusty", overrides=SHORT, policy_rate=25)
    seen, _, info = fly(env, seed=0)
    assert len(seen) == 6 and info["status"] == "completed"
    assert_same_flight(env.unwrapped.result(),
                       simulate(load_scenario("gusty", SHORT + ["seed=0"]), progress=False))


def test_the_slot_sees_followers_below_the_leaders_plane():
    """Followers on the cone below the leader (radius and neighbour errors zero) are off
    their slots by the drop; in the plane they are on them."""
    from quadformation.envs.observe import Observer, Tasks
    from quadformation.geometry import polygon_offsets
    from quadformation.layout import POS

    sc = load_scenario("x", SHORT)
    task = Tasks.of([sc])
    R, n = sc.formation.radius, 3
    x = np.zeros((1, 4, 12))
    x[0, 0, POS] = [1.0, 0.0, 2.0]
    drop = 0.45
    ring = polygon_offsets(np.sqrt(R**2 - drop**2), n, phase=0.3)
    pos = x[0, :, 6:11:2]  # a view: x, y, z of every drone (POS)
    assert np.array_equal(pos[:, 0], x[0, :, POS[0]])
    pos[1:] = pos[0] + ring[task.match[0]] - [0.0, 0.0, drop]
    side = sc.d * np.sqrt(R**2 - drop**2) / R
    terms = Observer(n).task_terms(x, task, np.array([R]), np.array([side]))
    np.testing.assert_allclose(terms["radius_error"], 0.0, atol=1e-12)
    np.testing.assert_allclose(terms["neighbour_error"], 0.0, atol=1e-12)
    assert (terms["slot_error"] > drop).all()
    pos[1:] = pos[0] + polygon_offsets(R, n, phase=0.3)[task.match[0]]
    terms = Observer(n).task_terms(x, task, np.array([R]), np.array([sc.d]))
    np.testing.assert_allclose(terms["slot_error"], 0.0, atol=1e-12)


def test_same_step_autoreset_returns_the_next_episode_at_once():
    """A vector env in SAME_STEP mode against one in NEXT_STEP mode, same seeds and
    actions: an ending step's final observation is the next-step env's, the observation
    returned with it is the one the next-step env returns a step later, and the episodes
    that follow are the same."""
    from gymnasium.vector import AutoresetMode

    from quadformation.envs.vector import FormationVectorEnv

    kw = dict(scenario="gusty", overrides=["sim.duration=0.08", "sim.final_window=0.04"],
              policy_rate=125)
    same = FormationVectorEnv(2, autoreset_mode=AutoresetMode.SAME_STEP, **kw)
    nxt = FormationVectorEnv(2, **kw)
    assert same.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    rng = np.random.default_rng(0)
    o1, _ = same.reset(seed=4)
    o2, _ = nxt.reset(seed=4)
    assert np.array_equal(o1, o2)
    ends = 0
    for _ in range(25):
        a = rng.uniform(-0.5, 0.5, same.action_space.shape)
        o1, r1, t1, tr1, i1 = same.step(a)
        o2, r2, t2, tr2, _ = nxt.step(a)
        assert np.array_equal(r1, r2) and np.array_equal(t1 | tr1, t2 | tr2)
        if (tr1 | t1).any():
            ends += 1
            assert np.array_equal(i1["final_obs"], o2) and i1["_final_obs"].all()
            o2, r2, *_ = nxt.step(a)  # its autoreset step
            assert np.array_equal(r2, [0.0, 0.0])
        assert np.array_equal(o1, o2)
    assert ends == 2  # 10 steps an episode
    with pytest.raises(ValueError, match="autoreset_mode.*accepted"):
        FormationVectorEnv(2, autoreset_mode=AutoresetMode.DISABLED, **kw)


def test_the_stable_baselines3_adapter_is_the_same_step_env():
    pytest.importorskip("stable_baselines3")
    from gymnasium.vector import AutoresetMode

    from quadformation.envs.sb3 import FormationSB3VecEnv
    from quadformation.envs.vector import FormationVectorEnv

    kw = dict(scenario="x", overrides=["sim.duration=0.08", "sim.final_window=0.04"],
              policy_rate=125)
    sb3 = FormationSB3VecEnv(2, **kw)
    ref = FormationVectorEnv(2, autoreset_mode=AutoresetMode.SAME_STEP, **kw)
    sb3.seed(7)
    assert np.array_equal(sb3.reset(), ref.reset(seed=7)[0])
    assert [i["seed"] for i in sb3.reset_infos] == [7, 8]
    a = np.full(sb3.action_space.shape, 0.2, np.float32)
    for k in range(10):
        obs, rew, dones, infos = sb3.step(np.stack([a, a]))
        o, r, term, trunc, info = ref.step(np.stack([a, a]))
        assert np.array_equal(obs, o) and np.array_equal(rew, r.astype(np.float32))
        assert np.array_equal(dones, term | trunc) and dones.all() == (k == 9)
    assert all(np.array_equal(i["terminal_observation"], info["final_obs"][w])
               and i["TimeLimit.truncated"] for w, i in enumerate(infos))
    with pytest.raises(TypeError, match="same step"):
        FormationSB3VecEnv(2, autoreset_mode=AutoresetMode.NEXT_STEP, **kw)


def test_a_policy_flown_as_a_law_at_a_policy_rate_sees_the_envs_observations():
    """PolicyLaw (the evaluation's law) at policy_rate = 50 Hz, gusty (noise, link delay
    and loss): asked once every five updates, with the env's relative observations (its
    last action included) bit for bit, and the same flight."""
    from quadformation.envs.episode import PolicyLaw

    a0 = np.array([[0.4, -0.2, 0.1], [0.0, 0.6, 0.0], [-0.4, 0.0, 0.2]])
    seen = []

    def policy(obs):
        seen.append(obs.copy())
        return a0 * np.sin(len(seen) / 3.0)

    env = FormationEnv("gusty", overrides=SHORT, policy_rate=50)
    sc = load_scenario("gusty", SHORT + ["seed=5"])
    res = simulate(sc, law=PolicyLaw(sc, policy, policy_rate=50), progress=False)
    obs, _ = env.reset(seed=5)
    stepped, k, done = [obs], 0, False
    while not done:
        k += 1
        obs, _, term, trunc, _ = env.step(a0 * np.sin(k / 3.0))
        stepped.append(obs)
        done = term or trunc
    assert len(seen) == len(stepped) - 1 == 10
    assert all(np.array_equal(a, b) for a, b in zip(seen, stepped))
    for name in ARRAYS:
        if name != "ref":  # the env's holds the corrected references
            mine, envs = getattr(res, name), getattr(env.unwrapped.result(), name)
            assert (mine is None and envs is None) or np.array_equal(mine, envs), name


def test_the_stable_baselines3_adapter_with_an_agent_per_follower():
    """agents=True: K n envs, each a follower of a world: its observation row, action row
    and own reward (the world's reward is their mean), its world's flags."""
    pytest.importorskip("stable_baselines3")
    from gymnasium.vector import AutoresetMode

    from quadformation.envs.parallel import FormationParallelEnv
    from quadformation.envs.sb3 import FormationSB3VecEnv
    from quadformation.envs.vector import BATCH_OVERRIDES, FormationVectorEnv

    short = ["sim.duration=0.08", "sim.final_window=0.04"]
    kw = dict(scenario="gusty", overrides=short, policy_rate=125)
    agents = FormationSB3VecEnv(2, agents=True, **kw)
    ref = FormationVectorEnv(2, autoreset_mode=AutoresetMode.SAME_STEP, **kw)
    par = FormationParallelEnv("gusty", overrides=short + list(BATCH_OVERRIDES),
                               policy_rate=125)
    assert agents.num_envs == 6 and agents.observation_space.shape == (23,)
    assert agents.action_space.shape == (3,)
    agents.seed(3)
    obs = agents.reset()
    o, _ = ref.reset(seed=3)
    p, _ = par.reset(seed=3)
    assert np.array_equal(obs, o.reshape(6, -1))
    assert np.array_equal(obs[:3], np.stack([p[a] for a in par.possible_agents]))
    rng = np.random.default_rng(1)
    for k in range(10):
        a = rng.uniform(-0.5, 0.5, (2, 3, 3)).astype(np.float32)
        obs, rew, dones, infos = agents.step(a.reshape(6, 3))
        o, r, term, trunc, info = ref.step(a)
        p, pr, *_ = par.step({name: a[0, i] for i, name in enumerate(par.possible_agents)})
        assert np.array_equal(rew, info["follower_rewards"].reshape(6).astype(np.float32))
        assert np.array_equal(rew[:3], np.array([pr[n] for n in par.possible_agents],
                                                dtype=np.float32))
        assert np.allclose(info["follower_rewards"].mean(axis=1), r, rtol=0, atol=0)
        assert np.array_equal(dones, np.repeat(term | trunc, 3)) and dones.all() == (k == 9)
    assert all(np.array_equal(infos[e]["terminal_observation"], info["final_obs"][e // 3,
                                                                              e % 3])
               for e in range(6))
