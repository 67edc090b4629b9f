"""The ``lab3d:`` suite, DeepMind Lab's levels rebuilt on ViZDoom: UDMF maps written from Python
(``maps``), the env (``env``), and the suite with its ``lab3d.`` section and probe (``suite``)."""

from explab.envs.lab3d.env import (
           TASKS,
           TASKS_V1,
           Lab3DEnv,
           Task,
           dmlab_buttons,
           require_labmaze,
           task_spec,
)
from explab.envs.lab3d.suite import Lab3DConfig, Lab3DSuite, make_probe

__all__ = ["TASKS", "TASKS_V1", "Lab3DConfig", "Lab3DEnv", "Lab3DSuite", "Task", "dmlab_buttons", "make_probe",
           "require_labmaze", "task_spec"]
