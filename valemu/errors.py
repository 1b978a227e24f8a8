"""Errors shared by every layer: the one place a user-facing failure is typed.

`ValemuError` is what the command line turns into a message and an exit code
instead of a traceback. `ConfigError` names the file and the key (a dotted
path into a TOML table, e.g. ``rig.plate.stiffness_n_per_m``) that is wrong.
"""

from __future__ import annotations


class ValemuError(Exception):
    """A failure the user caused or can fix; printed without a traceback."""

    exit_code = 2

    def __reduce__(self):
        # subclasses take their own constructor arguments, so a copy (pickled back from a
        # sweep's worker process) is rebuilt from the state, not by calling the constructor
        return (_restore, (type(self), self.args, self.__dict__))


def _restore(cls: type, args: tuple, state: dict) -> ValemuError:
    error = cls.__new__(cls)
    error.args = args
    error.__dict__.update(state)
    return error


class ConfigError(ValemuError):
    """A bad bench or scenario file (or a bad value given on the command line)."""

    def __init__(self, file: str, key: str, message: str):
        self.file = file
        self.key = key
        self.message = message
        where = f"{file}: {key}" if key else file
        super().__init__(f"{where}: {message}")
