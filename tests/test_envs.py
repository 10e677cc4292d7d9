"""The Gymnasium environments (ccdyn_gen/envs/, docs/control.md, Gymnasium): both pass
Gymnasium's checker, seeding is reproducible, the vector environment gives the numbers of
single environments (autoreset included), and bad arguments are refused by name."""
import subprocess
import sys
import warnings

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")
import ccdyn_gen.envs  # noqa: E402,F401  (registers the environments)
from ccdyn_gen.envs import ReachEnv, TendonVectorEnv, TrackEnv  # noqa: E402
from gymnasium.utils.env_checker import check_env  # noqa: E402

IDS = ("ccdyn/Reach-v0", "ccdyn/Track-v0")


def test_importing_ccdyn_gen_does_not_import_gymnasium():
    code = ("import sys, ccdyn_gen; from ccdyn_gen import Robot; Robot.paper()\n"
            "print('gymnasium' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "False"


@pytest.mark.parametrize("env_id", IDS)
def test_check_env(env_id):
    env = gym.make(env_id)
    with warnings.catch_warnings():
        # the observation (q, qd, ...) is unbounded on purpose; every other warning fails
        warnings.simplefilter("error")
        warnings.filterwarnings("ignore", message=".*Box observation space m.*infinity")
        check_env(env.unwrapped, skip_render_check=True)
    assert env.unwrapped.dt == 0.01


def test_make_vec_gives_the_batched_vector_environment():
    envs = gym.make_vec("ccdyn/Track-v0", num_envs=3, vectorization_mode="vector_entry_point")
    assert isinstance(envs, TendonVectorEnv) and envs.num_envs == 3
    obs, _ = envs.reset(seed=0)
    assert obs.shape == (3, 21) and obs.dtype == np.float32


def _rollout(env, seed, actions):
    obs = [env.reset(seed=seed)[0]]
    rewards = []
    for a in actions:
        o, r, *_ = env.step(a)
        obs.append(o)
        rewards.append(r)
    return np.array(obs), np.array(rewards)


@pytest.mark.parametrize("cls", [ReachEnv, TrackEnv])
def test_seeding_is_reproducible(cls):
    actions = np.random.default_rng(1).uniform(-1, 1, (3, 6)).astype(np.float32)
    obs1, rewards1 = _rollout(cls(), 7, actions)
    obs2, rewards2 = _rollout(cls(), 7, actions)
    np.testing.assert_array_equal(obs1, obs2)
    np.testing.assert_array_equal(rewards1, rewards2)
    other = cls().reset(seed=8)[0]
    assert not np.array_equal(other[15:], obs1[0][15:])   # another target


def test_reach_target_is_a_reachable_static_tip():
    env = ReachEnv()
    obs, _ = env.reset(seed=3)
    rng = np.random.Generator(np.random.PCG64(3))   # the generator reset(seed=3) makes
    tensions = rng.uniform(0.0, env.task.max_tension, 6)
    shape = env.robot.static_equilibrium(tensions, q0=env.task.q_rest)
    np.testing.assert_allclose(obs[15:18], env.robot.tip_position(shape), atol=1e-6)
    np.testing.assert_allclose(obs[:6], env.task.q_rest, atol=1e-6)   # at rest, slack
    assert np.all(obs[6:12] == 0) and np.all(obs[18:] == 0)


def test_track_target_moves_round_its_loop():
    env = TrackEnv()
    env.reset(seed=0)
    goal = env._goal
    t = np.linspace(0.0, 4.0, 401)
    pos, vel = env.task.target(np.repeat(goal[None], len(t), 0), t)
    np.testing.assert_allclose(pos[0], pos[-1], atol=1e-12)           # one period: closed
    assert 0.01 < np.ptp(pos[:, 0]) < 0.1                              # cm, not mm or m
    fd = np.gradient(pos, t, axis=0)
    scale = np.abs(vel).max()
    assert np.abs(fd[1:-1] - vel[1:-1]).max() < 0.1 * scale            # velocity is d/dt


def test_reach_terminates_at_the_target_and_truncates_at_the_step_limit():
    env = ReachEnv(tolerance=1.0)                 # everything is within 1 m
    env.reset(seed=0)
    _, _, terminated, truncated, info = env.step(np.zeros(6, np.float32))
    assert terminated and not truncated and info["distance"] < 1.0
    env = ReachEnv(max_episode_steps=2)
    env.reset(seed=0)
    flags = [env.step(-np.ones(6, np.float32))[2:4] for _ in range(2)]
    assert flags == [(False, False), (False, True)]


def test_reward_is_negative_distance_in_cm_and_effort():
    env = ReachEnv(effort_weight=0.5)
    env.reset(seed=0)
    obs, reward, _, _, info = env.step(np.ones(6, np.float32))   # every tendon at the bound
    distance = np.linalg.norm(obs[12:15] - obs[15:18])
    assert info["distance"] == pytest.approx(distance, abs=1e-6)
    assert reward == pytest.approx(-distance / 0.01 - 0.5, abs=1e-4)


@pytest.mark.parametrize("task, cls", [("reach", ReachEnv), ("track", TrackEnv)])
def test_vector_env_equals_single_envs(task, cls):
    """Four episodes of 3 steps over 7 steps: two autoresets each, next-step mode, as
    gymnasium's SyncVectorEnv of single environments."""
    B, steps = 4, 7
    options = dict(max_episode_steps=3)
    vec = TendonVectorEnv(task, num_envs=B, **options)
    sync = gym.vector.SyncVectorEnv([lambda: cls(**options) for _ in range(B)])
    actions = np.random.default_rng(2).uniform(-1, 1, (steps, B, 6)).astype(np.float32)
    o1, _ = vec.reset(seed=11)
    o2, _ = sync.reset(seed=11)
    np.testing.assert_allclose(o1, o2, rtol=0, atol=1e-6)
    truncated = []
    for k in range(steps):
        got, want = vec.step(actions[k]), sync.step(actions[k])
        truncated.append(bool(np.all(got[3])))
        np.testing.assert_allclose(got[0], want[0], rtol=0, atol=2e-5, err_msg=f"step {k}")
        np.testing.assert_allclose(got[1], want[1], rtol=0, atol=2e-3, err_msg=f"step {k}")
        np.testing.assert_array_equal(got[2], want[2])
        np.testing.assert_array_equal(got[3], want[3])
    assert truncated == [False, False, True, False, False, False, True]


@pytest.mark.parametrize("options, kind, words", [
    (dict(dt=-0.01), ValueError, "dt must be finite and > 0"),
    (dict(dt=0.5), ValueError, "dt must be <= 0.1"),
    (dict(dt="fast"), TypeError, "dt must be a number"),
    (dict(max_tension=0.0), ValueError, "max_tension must be finite and > 0"),
    (dict(max_episode_steps=2.5), TypeError, "max_episode_steps must be an integer"),
    (dict(tolerance=float("nan")), ValueError, "tolerance must be finite"),
    (dict(effort_weight=-1.0), ValueError, "effort_weight must be a finite number >= 0"),
    (dict(period=1.0), TypeError, "unknown option"),
    (dict(render_mode="human"), ValueError, "render_mode must be None"),
])
def test_bad_options_are_refused_by_name(options, kind, words):
    with pytest.raises(kind, match=words):
        ReachEnv(**options)


def test_bad_vector_arguments_are_refused_by_name():
    with pytest.raises(ValueError, match="num_envs must be finite and > 0"):
        TendonVectorEnv("reach", num_envs=0)
    with pytest.raises(ValueError, match="task must be one of"):
        TendonVectorEnv("fetch", num_envs=2)
    with pytest.raises(ValueError, match="seed must be None, an integer or a list"):
        TendonVectorEnv("reach", num_envs=2).reset(seed=[1, 2, 3])
    vec = TendonVectorEnv("reach", num_envs=2)
    vec.reset(seed=0)
    with pytest.raises(ValueError, match=r"action must have shape \(2, 6\)"):
        vec.step(np.zeros(6))


@pytest.mark.parametrize("action, words", [
    (np.zeros(5), r"action must have shape \(6,\)"),
    (np.full(6, np.nan), "action must be finite"),
    (np.full(6, 1.5), r"action must be in \[-1, 1\]"),
    ("pull", "action must be an array of numbers"),
])
def test_bad_actions_are_refused_by_name(action, words):
    env = ReachEnv()
    env.reset(seed=0)
    with pytest.raises((ValueError, TypeError), match=words):
        env.step(action)


def test_step_before_reset_is_refused():
    with pytest.raises(RuntimeError, match="call reset"):
        ReachEnv().step(np.zeros(6))


def test_bench_row_of_the_vector_environment():
    import io
    from ccdyn_gen.bench import envs as bench_envs
    out = io.StringIO()
    bench_envs.main(quick=True, file=out, batches=(2,))
    rows = [line for line in out.getvalue().splitlines() if line.startswith("| 2 |")]
    assert len(rows) == 1 and float(rows[0].split("|")[2]) > 0, out.getvalue()


def test_bench_takes_the_envs_section():
    from ccdyn_gen.cli.bench import SECTIONS
    from ccdyn_gen.bench.api import SECTIONS as RUNNERS
    assert "envs" in SECTIONS and "envs" in RUNNERS


def test_scripted_policy_reaches_the_targets():
    """The Jacobian-transpose policy of docs/control.md reaches five Reach targets, on a
    single environment and on the vector environment's observations alike."""
    from ccdyn_gen.envs.policies import JacobianTransposePolicy
    env = ReachEnv()
    policy = JacobianTransposePolicy(env.task)
    for seed in range(5):
        obs, _ = env.reset(seed=seed)
        for _ in range(env.max_episode_steps):
            obs, _, terminated, truncated, info = env.step(policy(obs))
            if terminated or truncated:
                break
        assert terminated and info["status"] == 0 and info["distance"] < 0.005, seed
    batch = np.stack([env.reset(seed=s)[0] for s in range(3)])
    np.testing.assert_array_equal(policy(batch)[1], policy(batch[1]))


class _StopsOnce:
    """The vector env's stepper, with robot 0 reported stopped (status -1) after step 1."""

    def __init__(self, stepper):
        self.stepper, self.calls, self.resets = stepper, 0, []

    def step(self, tensions):
        self.calls += 1
        return self.stepper.step(tensions)

    @property
    def status(self):
        status = np.array(self.stepper.status)
        if self.calls == 1:
            status[0] = -1
        return status

    def reset(self, q, qd, index=None):
        self.resets.append(None if index is None else list(np.atleast_1d(index)))
        return self.stepper.reset(q, qd, index=index)


def test_vector_env_terminates_a_stopped_robot_and_restarts_it_alone():
    vec = TendonVectorEnv("reach", num_envs=3, tolerance=1e-9)
    vec.reset(seed=0)
    vec._stepper = fake = _StopsOnce(vec._stepper)
    _, _, terminated, truncated, info = vec.step(np.zeros((3, 6), np.float32))
    assert terminated.tolist() == [True, False, False] and not truncated.any()
    assert info["status"].tolist() == [-1, 0, 0]
    assert fake.resets == [[0]]                  # held at rest until its autoreset
    obs, reward, terminated, _, info = vec.step(np.zeros((3, 6), np.float32))
    assert fake.resets == [[0], [0]]             # the new episode, robot 0 alone
    assert reward[0] == 0 and not terminated.any() and info["status"].tolist() == [0, 0, 0]
    np.testing.assert_allclose(obs[0, :12], np.concatenate([vec.task.q_rest, np.zeros(6)]),
                               atol=1e-6)


def test_plant_takes_about_one_integrator_step_per_environment_step():
    """Random actions (the tensions jumping by up to 30 N every 10 ms): the plant's damping
    (in every direction of bending, and axial) and the ESDIRK at the environments'
    tolerances take about one integrator step per environment step (measured 1.0; the
    paper's damping on the default method took about 180, Adams resolving the undamped
    axial ringing)."""
    B, steps = 4, 30
    env = TendonVectorEnv("reach", num_envs=B, max_episode_steps=1000)
    env.reset(seed=3)
    env.action_space.seed(3)
    for _ in range(steps):
        env.step(env.action_space.sample())
    stats = env._stepper.stats
    assert np.all(env._stepper.status == 0)
    assert sum(s["steps"] for s in stats) < 2 * B * steps
    assert sum(s["error_test_failures"] + s["nonlinear_failures"] for s in stats) < B * steps


@pytest.mark.slow  # over a second of CPU (docs/testing.md)
def test_plant_tolerances_keep_the_tip_within_a_millimetre():
    """The environments' stepper (rtol 1e-3) against the same plant integrated tightly, over
    2 s of random tensions: the tip within a fraction of a millimetre (measured 0.13 mm RMS,
    0.35 mm at most), well inside the 5 mm of Reach's tolerance."""
    from ccdyn_gen.envs.plant import DEFAULT_DT, make_stepper, tendon_robot
    robot = tendon_robot()
    q0 = robot.static_equilibrium(np.zeros(6))
    tensions = np.random.default_rng(1).uniform(0.0, 30.0, (200, 6))
    loose = make_stepper(robot, DEFAULT_DT)
    tight = robot.stepper(DEFAULT_DT, method="esdirk3", rtol=1e-7, atol=1e-10,
                          linear_solver="block")
    loose.reset(q0)
    tight.reset(q0)
    errors = []
    for T in tensions:
        q, _ = loose.step(T)
        q_ref, _ = tight.step(T)
        errors.append(np.linalg.norm(robot.tip_position(q) - robot.tip_position(q_ref)))
    errors = np.array(errors)
    assert np.sqrt(np.mean(errors ** 2)) < 0.5e-3 and errors.max() < 1e-3
