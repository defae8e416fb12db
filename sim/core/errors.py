"""keepsim exception classes.

Every error a user can cause by what they wrote (a scenario file, a policy table, a command-line option)
is one of these, and its message names the field, the value with its unit and the expected range. They
derive from ``ValueError`` so that code catching the generic misuse error keeps working.
"""

from __future__ import annotations


class KeepsimError(Exception):
    """Base class of every keepsim error."""


class ConfigError(KeepsimError, ValueError):
    """One bad field in a configuration table (a policy's sub-table, a recorder option, ...).

    Parameters
    ----------
    field : the key inside the table that is wrong, dotted for nested keys (``"gains.kp"``); ``""`` when
        the table as a whole is wrong (an unknown policy kind, say).
    message : what is wrong, with the value, its unit and the expected range
        (``"must be > 0 (km), got -1.0"``).

    Examples
    --------
    >>> str(ConfigError("max_decay_km", "must be > 0 (km), got -1.0"))
    'max_decay_km: must be > 0 (km), got -1.0'
    """

    def __init__(self, field: str, message: str) -> None:
        self.field = str(field)
        self.message = str(message)
        super().__init__(f"{self.field}: {self.message}" if self.field else self.message)


class ScenarioError(KeepsimError, ValueError):
    """A scenario that cannot be run, with every problem found, one ``file:line: field: message`` each.

    Parameters
    ----------
    messages : the problems, in file order; ``str(error)`` joins them one per line so that the CLI can
        print the error as it is.

    Examples
    --------
    >>> err = ScenarioError(["walker.toml:23: spacecraft.mass_kg: must be > 0 (kg), got -5.0"])
    >>> err.messages[0].split(": ")[1]
    'spacecraft.mass_kg'
    """

    def __init__(self, messages: list[str] | tuple[str, ...] | str) -> None:
        if isinstance(messages, str):
            messages = [messages]
        self.messages: tuple[str, ...] = tuple(str(m) for m in messages)
        super().__init__("\n".join(self.messages))


class PlanError(KeepsimError, ValueError):
    """A plan that cannot be made or is not valid.

    Raised by the engine when a policy returns a malformed plan (the message names the row and column; the
    check is logged as a ``plan_rejected`` event and the run goes on) and by planners that find no burn
    meeting their target (the message says why; e.g. :mod:`policies.plane_rotation`).
    """
