"""Errors of the online system; each message names the problem and the fix."""
from gaitcast.errors import GaitcastError


class SourceError(GaitcastError, ValueError):
    """A sample source cannot be opened or does not match the bundle."""


class SinkError(GaitcastError, ValueError):
    """A target sink (the link to the exoskeleton) cannot be opened or used."""


class SessionLogError(GaitcastError, ValueError):
    """A session log folder is missing, incomplete or of another format."""
