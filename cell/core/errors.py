"""The one exception type that user-facing input errors are reported with."""


class CellInputError(ValueError):
    """A scenario, model or log file that cannot be used, with the file and
    what is wrong in the message (never a traceback from deep inside)."""

    def __init__(self, path, problem):
        self.path = str(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")
