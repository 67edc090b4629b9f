"""The ``arm:`` suite, the arm report's 7-DOF arm: its MJCF (``model``), the env (``env``), and
the suite with its ``arm.`` section and probe (``suite``)."""

from explab.envs.arm.env import ACTION_BOUND, HOME, OBS_EE, REACH_WEIGHTS, TASKS, ArmEnv, Task
from explab.envs.arm.suite import ArmConfig, ArmProbe, ArmSuite, start_ee

__all__ = ["ACTION_BOUND", "HOME", "OBS_EE", "REACH_WEIGHTS", "TASKS", "ArmConfig", "ArmEnv", "ArmProbe", "ArmSuite",
           "Task", "start_ee"]
