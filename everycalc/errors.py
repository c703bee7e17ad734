"""The one exception type for problems a user can fix in their input."""


class EveryCalcError(ValueError):
    """A message of one sentence that names the key and the fix.

    The command line prints it and exits with code 2; nothing else is caught there,
    so a real bug still shows its traceback.
    """
