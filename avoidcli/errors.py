"""The one exception type for mistakes a user can fix.

The CLI turns an ``AvoidError`` into a single line on stderr and exit code 1;
anything else is a bug and keeps its traceback. Set ``AVOID_DEBUG=1`` (or pass
``--debug``) to see the traceback of an ``AvoidError`` too.
"""


class AvoidError(Exception):
    """A user-facing error: the message names the file, the field or line, and the fix."""
