"""The one exception a command raises for a user's mistake (one line, exit code 2). Its own
module, so that ``python -m pad.cli`` (module ``__main__``) and the modules that import
``pad.cli`` raise and catch the same class."""


class UserError(Exception):
    """A mistake of the user's: printed as one line, exit code 2."""


def one_line(e: BaseException) -> str:
    """An error as one line for a user: an OSError's file and reason, a file that is not text,
    else its text (the CLI's and an actor's start-up errors)."""
    if isinstance(e, OSError) and e.filename:
        return f"{e.filename}: {e.strerror}"
    if isinstance(e, UnicodeDecodeError):
        return f"a file is not UTF-8 text ({e.reason} at byte {e.start})"
    return str(e)
