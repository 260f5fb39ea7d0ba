"""Errors that any front end reports as one line (the CLI's ``aiea: error: …``), whatever layer raises them.

The domain defines them so that the layers above it (``workers/``, ``api/``) can raise them without
importing a front end.
"""

from __future__ import annotations


class SetupError(Exception):
    """The environment a command runs in is wrong (e.g. ``RAY_ADDRESS`` names a cluster that does not
    answer): not a bug, so its message is the whole story and no traceback is shown."""
