"""The one exception type that user-facing input errors are reported with,
and the "did you mean" hint its messages give for a mistyped name."""

import difflib


class CellInputError(ValueError):
    """A scenario, model or log file that cannot be used, with the file and
    what is wrong in the message (never a traceback from deep inside)."""

    def __init__(self, path, problem):
        self.path = str(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")


def did_you_mean(name, choices):
    """"; did you mean 'rho'?" for the choice nearest a mistyped `name`,
    or "" when none is near."""
    close = difflib.get_close_matches(str(name), list(choices), n=1)
    return f"; did you mean {close[0]!r}?" if close else ""
