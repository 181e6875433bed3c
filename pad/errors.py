"""The one exception a command raises for a user's mistake (one line, exit code 2). Its own
module, so that ``python -m pad.cli`` (module ``__main__``) and the modules that import
``pad.cli`` raise and catch the same class."""


class UserError(Exception):
    """A mistake of the user's: printed as one line, exit code 2."""
