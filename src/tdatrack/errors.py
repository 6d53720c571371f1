"""The one exception type the CLI turns into a one-line message and exit code 2."""


class TdaError(Exception):
    """A user-facing error: bad input, a missing file, a wrong checkpoint.

    The message must name what is wrong (file, line, argument); the CLI prints it
    on one line, without a traceback, and exits with code 2.
    """
