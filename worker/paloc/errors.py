"""User-facing errors: one line that names the file or field and what is wrong.

The CLI prints ``str(error)`` without a traceback and exits non-zero; the API turns it
into a 4xx JSON body. Anything that is not a ``PalocError`` is a bug and keeps its traceback.
"""


class PalocError(Exception):
    """An expected failure caused by the input (bad file, wrong option, failed fit)."""


class InputFileError(PalocError):
    """A file could not be read or does not contain what it should."""

    def __init__(self, path: object, problem: str):
        self.path = str(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")


class ConfigError(PalocError):
    """A configuration field or command-line option has an invalid value."""

    def __init__(self, field: str, problem: str):
        self.field = field
        self.problem = problem
        super().__init__(f"{field}: {problem}")
