"""Exception hierarchy: every error haptwin raises on purpose is a ``HaptwinError``."""


class HaptwinError(Exception):
    """Root of haptwin's own errors."""


class ConfigError(HaptwinError, ValueError):
    """A configuration value is invalid; the message names the parameter and the value."""

    def __init__(self, parameter: str, message: str) -> None:
        self.parameter = parameter
        super().__init__(f"{parameter}: {message}")


class AssetError(HaptwinError, FileNotFoundError):
    """A robot description file (URDF, mesh) could not be found."""
