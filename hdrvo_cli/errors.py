"""The one exception type that reaches the user as a one-line error."""


class HdrvoError(Exception):
    """A user-facing error: bad input, missing file, refused overwrite.

    The CLI prints ``hdrvo: error: <message>`` on stderr and exits with status 2; library
    callers can catch it like any exception. Messages are one line and name the offending file.
    """
