"""The Chaka-50 pitch-attitude environment.

``import envs`` registers ``ChakaPitch-v0`` (MDP: observes [theta - theta_des, q]) and
``ChakaPitchPOMDP-v0`` (observes theta - theta_des only) with gymnasium. The package is
``envs`` in a checkout (the editable install) and ``sb3_tabq_envs`` when installed from the
wheel, which installs no generic top-level name; its modules import each other relatively.
The batched :class:`ChakaPitchVecEnv` is the same task for N aircraft, as an SB3 VecEnv.
"""

from gymnasium.envs.registration import register, registry

from .aircraft import CRUISE, PHASES, TAKEOFF, get_derivatives
from .dynamics import FlightModel, make_flight_model, rk4_step, state_derivative
from .pitch_env import ChakaPitchEnv
from .reward import REWARD_PRESETS, RewardConfig, get_reward_config
from .task import PitchTrackingTask, TaskConfig, make_task_config
from .trim import default_altitude_m, longitudinal_modes, trim
from .vec_env import ChakaPitchVecEnv

__all__ = [
    "CRUISE",
    "PHASES",
    "REWARD_PRESETS",
    "TAKEOFF",
    "ChakaPitchEnv",
    "ChakaPitchVecEnv",
    "FlightModel",
    "PitchTrackingTask",
    "RewardConfig",
    "TaskConfig",
    "default_altitude_m",
    "get_derivatives",
    "get_reward_config",
    "longitudinal_modes",
    "make_flight_model",
    "make_task_config",
    "rk4_step",
    "state_derivative",
    "trim",
]

# ``__name__``: envs in a checkout, sb3_tabq_envs from the wheel
if "ChakaPitch-v0" not in registry:
    register(id="ChakaPitch-v0", entry_point=f"{__name__}.pitch_env:ChakaPitchEnv",
             max_episode_steps=None, kwargs={"observation": "mdp"})
if "ChakaPitchPOMDP-v0" not in registry:
    register(id="ChakaPitchPOMDP-v0", entry_point=f"{__name__}.pitch_env:ChakaPitchEnv",
             max_episode_steps=None, kwargs={"observation": "pomdp"})
