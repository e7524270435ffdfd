"""Errors a user can cause: printed by the CLI with the offending name, never as a traceback."""


class UserError(Exception):
    """A mistake of the user (an option, a file, a value): exit status 2."""


class ConfigError(UserError):
    """A bad configuration value; the message names the key or parameter and the reason."""


class DivergenceError(RuntimeError):
    """The closed loop left the region where the numbers mean anything (non-finite or runaway)."""
