"""The one family of errors for bad input: a config key, a data file, a checkpoint, a run
folder. Each message names the file (and the key or field) and what was expected; the CLI
prints it as one line. Any other exception is a bug and keeps its traceback."""

from __future__ import annotations


class InputError(ValueError):
    """Bad input from the user or from a file; the message names the file and the field."""


class ConfigError(InputError):
    """A command's configuration is invalid; the message names the key or the config file."""


class ShardError(InputError):
    """A shard or the manifest is missing, truncated, corrupted or inconsistent."""


class GraphError(InputError):
    """A graph file (``graphs/<key>/<video>.npz``) is missing, damaged or stale."""


class FeatureError(InputError):
    """A feature cache (``features/<key>/<video>.npz``) is missing, damaged or stale."""


class EpisodeError(InputError):
    """An episode file is missing, damaged or not in the Habitat episode layout."""


class CheckpointError(InputError):
    """A network or encoder checkpoint is missing, not a checkpoint, or of another network."""


class RunFolderError(InputError):
    """A run folder cannot be written, or holds work made with other settings, or its
    journal is damaged."""
