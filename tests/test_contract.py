"""The environment contract, checked while a run trains: each breach is one line that
names the id, what was expected and what was found (and the step), before anything
reaches the replay buffer; the privileged state of a simulator that does not report it
comes from ``PrivilegedState(env, state_fn)``."""

import subprocess
import sys
import textwrap

import gymnasium as gym
import numpy as np
import pytest

from guidedrl.envs import MaskObservation, PrivilegedState
from guidedrl.envs.contract import EnvContract, EnvContractError

FAULTY = textwrap.dedent(
    '''
    import gymnasium as gym
    import numpy as np


    class Faulty(gym.Env):
        """A 3-d observation in [-1, 1] and a 2-d state; ``fault`` breaks it at step 4."""

        observation_space = gym.spaces.Box(-1.0, 1.0, (3,), np.float32)
        action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)

        def __init__(self, fault="none"):
            self.fault, self.t = fault, 0

        def reset(self, seed=None, options=None):
            super().reset(seed=seed)
            self.t = 0
            return np.zeros(3, np.float32), {"state": np.zeros(2, np.float32)}

        def step(self, action):
            self.t += 1
            obs, reward = np.full(3, 0.5, np.float32), 1.0
            state = np.ones(2, np.float32)
            if self.t == 4:
                f = self.fault
                if f == "nan-obs":
                    obs[1] = np.nan
                elif f == "nan-reward":
                    reward = float("inf")
                elif f == "nan-state":
                    state[0] = np.nan
                elif f == "state-shape":
                    state = np.ones(3, np.float32)
                elif f == "state-dtype":
                    state = np.ones(2, np.float64)
                elif f == "outside":
                    obs[2] = 2.5
                elif f == "no-state":
                    return obs, reward, False, self.t >= 50, {}
            return obs, reward, False, self.t >= 50, {"state": state}


    for fault in ("none", "nan-obs", "nan-reward", "nan-state", "state-shape",
                  "state-dtype", "outside", "no-state"):
        gym.register(f"faulty/{fault}-v0", entry_point=Faulty, kwargs={"fault": fault})


    class DictObs(Faulty):
        observation_space = gym.spaces.Dict({"x": gym.spaces.Box(-1.0, 1.0, (3,))})


    gym.register("faulty/dict-v0", entry_point=DictObs)
    '''
)


@pytest.fixture
def faulty(tmp_path, monkeypatch):
    (tmp_path / "faulty.py").write_text(FAULTY)
    monkeypatch.syspath_prepend(str(tmp_path))
    import faulty  # noqa: F401  (registers the ids, once per process)

    return tmp_path


def run(env_id, steps=10):
    env = EnvContract(gym.make(env_id), env_id)
    env.reset(seed=0)
    for _ in range(steps):
        env.step(np.zeros(1, np.float32))


@pytest.mark.parametrize(
    "fault,message",
    [
        ("nan-obs", "expected a finite observation at step 4 of an episode (step 4 of this "
                    "env), found [0.5, nan, 0.5] (1 non-finite of 3)"),
        ("nan-reward", "expected a finite reward at step 4 of an episode"),
        ("nan-state", 'expected a finite info["state"] at step 4'),
        ("state-shape", 'expected info["state"] of shape (2,) and dtype float32 at step 4 of'),
        ("state-dtype", "found shape (2,) and dtype float64"),
        ("outside", "expected an observation within its declared space at step 4 of an "
                    "episode (step 4 of this env), found entry 2 = 2.5 outside [-1, 1]"),
        ("no-state", 'expected info["state"] at step 4'),
    ],
)  # fmt: skip
def test_each_breach_is_one_line_naming_id_expected_found_and_step(faulty, fault, message):
    run("faulty/none-v0")  # the sound env passes
    with pytest.raises(EnvContractError) as e:
        run(f"faulty/{fault}-v0")
    assert str(e.value).startswith(f"faulty/{fault}-v0: expected "), e.value
    assert message in str(e.value) and "\n" not in str(e.value), e.value


def test_a_dict_observation_space_names_flatten_observation(faulty):
    with pytest.raises(EnvContractError, match=r"expected a flat Box observation space, found "
                       r"Dict.*FlattenObservation"):  # fmt: skip
        EnvContract(gym.make("faulty/dict-v0"), "faulty/dict-v0")


def test_training_stops_before_the_bad_transition_reaches_the_buffer(faulty, small):
    from guidedrl.training import train

    cfg = small(algo="guided-sac", env="faulty/nan-state-v0", steps=200, start_steps=50,
                update_after=50, checkpoint_every=0)  # fmt: skip
    with pytest.raises(EnvContractError, match=r"at step 4 of an episode \(step 4 of"):
        train(cfg)


def test_the_cli_exits_2_with_one_line(faulty):
    r = subprocess.run(
        [sys.executable, "-m", "guidedrl", "train", "--algo", "sac", "--env",
         "faulty:faulty/outside-v0", "--steps", "200", "--start-steps", "100",
         "--update-after", "100", "--no-progress", "--out", "run",
         "--no-tensorboard"],
        capture_output=True, text=True, cwd=faulty, timeout=300,
    )  # fmt: skip
    assert r.returncode == 2, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "faulty:faulty/outside-v0: expected an observation within its declared" in r.stderr


def test_privileged_state_from_a_state_fn_and_a_mask_on_any_box_env():
    def mujoco_state(env):
        data = env.unwrapped.data
        return np.concatenate([data.qpos, data.qvel])

    env = MaskObservation(PrivilegedState(gym.make("Hopper-v4"), mujoco_state), dims=[5, 6])
    obs, info = env.reset(seed=0)
    data = env.unwrapped.data
    np.testing.assert_array_equal(info["state"], np.float32(np.concatenate([data.qpos, data.qvel])))
    assert info["state"].dtype == np.float32 and obs[5] == obs[6] == 0.0
    obs, _, _, _, info = env.step(env.action_space.sample())
    np.testing.assert_array_equal(info["state"][6:], np.float32(env.unwrapped.data.qvel))
    # a masked Pendulum (no MuJoCo) works the same way
    env = MaskObservation(PrivilegedState(gym.make("Pendulum-v1")), dims=[2])
    obs, info = env.reset(seed=0)
    assert obs[2] == 0.0 and info["state"][2] != 0.0


def test_the_wrappers_docstring_examples_run():
    import doctest

    import guidedrl.envs.wrappers as wrappers

    result = doctest.testmod(wrappers)
    assert result.attempted >= 8 and result.failed == 0, result


def test_the_wrappers_finite_checks_are_one_line_errors_too():
    """A plain env gets its state from PrivilegedState, whose finite check fires first:
    a GuidedRLError (one line from the CLI), still a ValueError."""
    from guidedrl.errors import GuidedRLError

    env = PrivilegedState(gym.make("Pendulum-v1"))
    env.reset(seed=0)
    with pytest.raises(GuidedRLError, match="action contains NaN") as e:
        env.step(np.array([np.nan], np.float32))
    assert isinstance(e.value, ValueError)
