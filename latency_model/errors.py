"""The one error type of bad input: a scenario, a command-line value or a file that cannot be used.

Every check of the package raises :class:`ScenarioError` with one line per problem, each naming the key, the
value and what is allowed; the command line prints those lines and exits with status 2.
"""

from __future__ import annotations


class ScenarioError(ValueError):
    """A scenario that does not validate. ``messages`` holds one line per problem."""

    def __init__(self, messages: list[str]):
        self.messages = list(messages)
        super().__init__("\n".join(self.messages))

