"""Errors a user can act on: the CLI prints the message on one line and exits non-zero."""


class UserError(Exception):
    """Bad input or an impossible request; `code` is stable, the message says what to do."""

    exit_code = 2

    def __init__(self, message: str, code: str = "bad_input") -> None:
        super().__init__(message)
        self.code = code
        self.message = message
