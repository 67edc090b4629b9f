"""The one exception type users see: it names the problem and the fix, never a deep traceback."""


class ExplabError(Exception):
    """A user-facing error (bad config, unknown id, corrupt checkpoint); the CLI prints it plainly."""


class ConfigError(ExplabError):
    """A config key, type or value is wrong."""


class CheckpointError(ExplabError):
    """A checkpoint is missing, truncated or from an incompatible run."""


class DivergenceError(ExplabError):
    """Training produced NaN or Inf (a loss, a bonus or the weights)."""
