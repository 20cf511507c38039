"""coralmeter: coral volume and surface area from sparse multi-view images."""

__version__ = "0.33.0"
