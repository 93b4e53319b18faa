"""The one exception type that user-facing commands turn into a one-line message and exit status 2."""


class InputError(ValueError):
    """Bad user input: a file, field, frame or option. ``str(err)`` is the whole one-line message."""

    def __init__(self, where: str, problem: str) -> None:
        super().__init__(f"{where}: {problem}")
        self.where = where
        self.problem = problem
