"""The one base of every error affordhub raises on purpose: `AffordhubError`.

An `AffordhubError` is a problem with the user's input or environment that a message can explain (a bad
argument, an unusable folder, a corrupt checkpoint). The `affordhub` CLI prints it as one line,
`affordhub <command>: error: <message>`, and exits with `exit_code` (2 unless the class says otherwise);
any other exception is a bug and keeps its traceback. This module imports nothing, so every layer may use it.
"""


class AffordhubError(Exception):
    """Base of the errors affordhub raises for bad input; the CLI prints the message, not a traceback."""

    exit_code = 2
