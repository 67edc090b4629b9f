"""A sweep's runs as Ray tasks (``explab sweep --ray ADDRESS``): Ray sends a run again when
its worker dies, and the new attempt resumes from the run's last checkpoint."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from explab.errors import ExplabError
from explab.experiments.runners import Job, run_cell

#: times Ray sends a run again after its worker died
RAY_RETRIES = 3


def sweep_ray(todo: list[Job], address: str, log: Callable[[str], None],
              finished: Callable[[dict[str, Any]], None] | None = None) -> list[dict[str, Any]]:
    try:
        import ray
    except ImportError:
        raise ExplabError("--ray needs Ray: pip install 'explab[cluster]'") from None
    try:
        ray.init(address=None if address == "local" else address, include_dashboard=False,
                 log_to_driver=False, ignore_reinit_error=True)
    except (ConnectionError, RuntimeError, ValueError) as err:
        raise ExplabError(f"--ray {address}: no Ray cluster could be reached ({err}). Start one "
                          "(`ray start --head` on the head node), or pass --ray local for a Ray "
                          "instance on this machine") from None
    try:
        # A worker that dies (a node lost, a process killed) has its run sent again, up to
        # RAY_RETRIES times; the new attempt resumes from the run's last checkpoint.
        remote = ray.remote(num_cpus=1, max_retries=RAY_RETRIES)(run_cell)
        refs = [remote.remote(data, str(run_dir.resolve()), 1) for _, data, run_dir in todo]
        log(f"sent {len(refs)} runs to the Ray cluster")
        out: dict[Any, dict[str, Any]] = {}
        waiting = list(refs)
        while waiting:
            ready, waiting = ray.wait(waiting, num_returns=1)
            out[ready[0]] = ray.get(ready[0])
            if finished is not None:
                finished(out[ready[0]])
        return [out[r] for r in refs]
    finally:
        ray.shutdown()
