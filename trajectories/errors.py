"""Errors raised for bad user input to motion plans."""


class PlanError(ValueError):
    """A motion plan (built-in name, JSON file or Python object) is invalid.

    The message names the source, the link and the field, what was wrong and what is
    allowed; the command line prints it without a traceback and exits with code 2.
    """
