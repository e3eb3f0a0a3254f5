"""The exception tree of ``jamming_sim``.

Every error the package raises on purpose derives from :class:`JammingSimError`.
"""

from __future__ import annotations


class JammingSimError(Exception):
    """Base class of every error raised on purpose by ``jamming_sim``."""


class ModelInputError(JammingSimError, ValueError):
    """A model input is non-physical or outside the model's validity; the message names it."""


class InfeasibleDesignError(JammingSimError):
    """No design meets the requested targets; the message says which target and why."""


class EmulatorError(JammingSimError):
    """A device emulator could not be started or was driven outside its contract."""


class RigConfigError(JammingSimError, ValueError):
    """A rig description file is malformed; the message names the file, the key and the need."""
