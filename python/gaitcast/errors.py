"""Errors that gaitcast raises for bad input: each message names the problem and the fix."""


class GaitcastError(Exception):
    """Base class: a user-facing error; the CLI prints its message without a traceback."""


class DataError(GaitcastError, ValueError):
    """A recording or dataset is malformed or unusable."""


class ConfigError(GaitcastError, ValueError):
    """A configuration value or key is invalid."""


class BundleError(GaitcastError, ValueError):
    """A model bundle is incomplete, altered or of another schema version."""
