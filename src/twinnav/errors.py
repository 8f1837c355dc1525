"""The one family of errors a user can cause (after ``gymnasium.error``).

Every layer raises a subclass of :class:`TwinnavError` for a problem with what the user handed
us (a file, a CLI value, a message); the CLI is the only place that turns one into a line on
stderr and exit code 2. Each error keeps its constructor arguments in ``args`` so it pickles,
and a worker process can hand it back to the driver unchanged.
"""

from __future__ import annotations

EXIT_USER_ERROR = 2
"""Exit code of a command stopped by a :class:`TwinnavError`."""


class TwinnavError(Exception):
    """A problem with what the user handed us: ``str()`` is one line naming what and where."""

    def __str__(self) -> str:
        return " ".join(str(self.args[0] if self.args else "").split())


class UserError(TwinnavError):
    """A bad command-line value or request: the message names the option and the problem."""


class SourcedError(TwinnavError):
    """A bad field of a file: names the file (``source``), the key path and the problem."""

    def __init__(self, source: str, key: str, problem: str):
        super().__init__(source, key, problem)
        self.source, self.key, self.problem = source, key, problem

    def __str__(self) -> str:
        where = f"{self.source}: {self.key}" if self.key else self.source
        return " ".join(f"{where}: {self.problem}".split())


class ScenarioError(SourcedError, ValueError):
    """A scenario that cannot be used."""


class RealityError(SourcedError, ValueError):
    """A reality-gap profile that cannot be used."""


class ConfigError(TwinnavError, ValueError):
    """An invalid configuration value; the message names the key and the problem."""


class CheckpointError(TwinnavError):
    """A checkpoint or policy file that could not be written or read."""

    def __init__(self, path, reason: str) -> None:
        super().__init__(str(path), " ".join(str(reason).split()))
        self.path, self.reason = self.args

    def __str__(self) -> str:
        return f"checkpoint {self.path}: {self.reason}"
