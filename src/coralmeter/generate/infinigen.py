"""The ``infinigen`` backend: Infinigen's coral factories inside Blender's ``bpy`` (optional extra)."""

from __future__ import annotations

from coralmeter.errors import CoralmeterError, MissingExtraError
from coralmeter.generate.base import Coral


class InfinigenGenerator:
    """Infinigen corals, as in the paper; needs ``bpy`` and ``infinigen`` installed."""

    name = "infinigen"
    morphologies = ("infinigen",)

    def generate(self, seed: int, morphology: str, resolution: int) -> Coral:
        """Raises:
            MissingExtraError: when ``bpy`` or ``infinigen`` is not installed.
            CoralmeterError: when they are: the Blender export and watertight repair are not
                part of this version.
        """
        try:
            import bpy  # noqa: F401
            import infinigen  # noqa: F401
        except ImportError as error:
            raise MissingExtraError("bpy and infinigen", "infinigen", "the infinigen generator") from error
        raise CoralmeterError("the infinigen generator is not implemented in this version: use --generator procedural")
