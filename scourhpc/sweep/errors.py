"""The sweep's one error type."""


class SweepError(Exception):
    """Bad sweep file or sweep input; the message is meant for the user (one line)."""
