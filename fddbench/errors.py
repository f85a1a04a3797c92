"""User-facing input errors: one line naming the file, the key and what is allowed."""

from __future__ import annotations


class InputError(Exception):
    """Bad user input; the CLI prints ``str(err)`` on one line and exits with code 2.

    Parameters
    ----------
    source : str
        File (or option) the bad value came from.
    key : str
        Dotted key inside it, e.g. ``sensor.position_noise_m``.
    problem : str
        What is wrong.
    allowed : str, optional
        What would be accepted.
    """

    def __init__(self, source: str, key: str, problem: str, allowed: str | None = None) -> None:
        self.source, self.key, self.problem, self.allowed = source, key, problem, allowed
        msg = f"{source}: {key}: {problem}" if key else f"{source}: {problem}"
        if allowed:
            msg += f" (allowed: {allowed})"
        super().__init__(msg)


class ScenarioError(InputError):
    """A scenario file that cannot be used."""
