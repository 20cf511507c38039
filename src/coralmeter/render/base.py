"""The render stage's configuration: the paper's rendering setup (section 3.2) as defaults."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

from coralmeter.errors import CoralmeterError

DEPTH_BACKENDS: tuple[str, ...] = ("raycast", "vtk")
"""Ways to compute masks and depth: exact ray casting (Embree) or VTK's z-buffer."""

MIN_MARGIN = 0.5
"""The closest capture: half the bounding sphere's radius fills the frame's narrower half."""

FOV_MODES: tuple[str, ...] = ("view", "coral")
"""Whether the field of view is drawn once per view or once per coral."""

BACKGROUNDS: tuple[str, ...] = ("black", "uniform", "reef", "mixed")
"""What lies behind the coral in the colour images: nothing (black), one plain colour, or a textured reef floor."""


@dataclass
class RenderConfig:
    """How to render a coral mesh into a scene folder (defaults follow the paper)."""

    width: int = 1024
    """Image width in pixels."""
    height: int = 768
    """Image height in pixels."""
    layout: str = "ring"
    """Camera layout: ring (full 360° circle), section80 (an 80°x80° spherical section) or sphere (Fibonacci)."""
    views: int | None = None
    """Number of views; None = the layout's default (ring 30, section80 16, sphere 30)."""
    fov_range_deg: tuple[float, float] = (22.0, 40.0)
    """Vertical field of view is drawn uniformly from this range, degrees."""
    fov_per: str = "view"
    """Draw the field of view once per "view" or once per "coral"."""
    elevation_range_deg: tuple[float, float] = (15.0, 45.0)
    """Ring layout: camera elevation above the horizontal plane, drawn once per coral, degrees."""
    section_span_deg: float = 80.0
    """Section layout: azimuth and elevation span of the spherical section, degrees."""
    section_elevation_deg: float = 40.0
    """Section layout: elevation of the section's centre, degrees."""
    aim_jitter: float = 0.05
    """Largest offset of the aim point from the coral's centre, as a fraction of its bounding radius."""
    translation: float = 0.05
    """Largest sideways camera translation (shifts the coral in the frame), fraction of the bounding radius."""
    margin: float = 1.05
    """The camera distance makes the bounding sphere, enlarged by this factor, fit the frame (below 1: a close-up, the colony overflowing the frame)."""
    lights: int = 32
    """Number of scene lights, evenly spread in azimuth."""
    light_elevation_range_deg: tuple[float, float] = (10.0, 80.0)
    """Each light's elevation is drawn uniformly from this range, degrees."""
    light_intensity: float = 0.18
    """Intensity of each scene light."""
    ambient: float = 0.2
    """Ambient lighting coefficient of the (opaque) coral material."""
    diffuse: float = 0.9
    """Diffuse lighting coefficient."""
    specular: float = 0.4
    """Specular lighting coefficient."""
    specular_power: float = 100.0
    """Specular exponent (the paper does not give it; PyVista's default)."""
    default_color: tuple[int, int, int] = (232, 128, 104)
    """RGB colour, 0-255, of meshes without vertex colours."""
    anti_aliasing: bool = True
    """Smooth the RGB images' edges (VTK's SSAA); masks and depth are never anti-aliased."""
    no_rgb: bool = False
    """Write only masks and depth (ray casting only, no rasteriser): much faster."""
    depth_backend: str = "raycast"
    """Masks and depth from "raycast" (exact, fast) or "vtk" (the rasteriser's z-buffer)."""
    texture: float = 0.0
    """Strength of fine surface detail on the coral's colours (polyps, growth lines, speckle; 1 = natural); 0 = off."""
    background: str = "black"
    """Colour images' background: "black", "uniform" (one plain colour per coral), "reef" (textured ground, water)
    or "mixed" (one of the three drawn per coral)."""
    marker: float = 0.0
    """Side, in scene units, of an ArUco marker (4x4_50, id 0, on white) on the ground beside the colony; 0 = none."""
    seed: int = 0
    """Global seed, combined with each coral's seed."""

    def validate(self) -> "RenderConfig":
        """Check the values and return self.

        Raises:
            CoralmeterError: naming the first bad value and the valid choices.
        """
        if self.views is not None and self.views < 1:
            raise CoralmeterError(f"--views must be at least 1, got {self.views}")
        if self.width < 2 or self.height < 2:
            raise CoralmeterError(f"image size must be at least 2x2 pixels, got {self.width}x{self.height}")
        if self.depth_backend not in DEPTH_BACKENDS:
            raise CoralmeterError(f"unknown depth backend {self.depth_backend!r}: choose one of {', '.join(DEPTH_BACKENDS)}")
        if self.background not in BACKGROUNDS:
            raise CoralmeterError(f"unknown background {self.background!r}: choose one of {', '.join(BACKGROUNDS)}")
        for name in ("texture", "marker"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise CoralmeterError(f"{name} must be a number >= 0 (0 = off), got {value!r}")
        if self.fov_per not in FOV_MODES:
            raise CoralmeterError(f"unknown fov_per {self.fov_per!r}: choose one of {', '.join(FOV_MODES)}")
        low, high = self.fov_range_deg
        if not 0.0 < low <= high < 180.0:
            raise CoralmeterError(f"fov_range_deg must satisfy 0 < low <= high < 180, got {low}, {high}")
        for name in ("elevation_range_deg", "light_elevation_range_deg"):
            low, high = getattr(self, name)
            if not -90.0 <= low <= high <= 90.0:
                raise CoralmeterError(f"{name} must satisfy -90 <= low <= high <= 90, got {low}, {high}")
        if self.aim_jitter < 0 or self.translation < 0:
            raise CoralmeterError("aim_jitter and translation must be >= 0")
        if not self.margin >= MIN_MARGIN:
            raise CoralmeterError(f"margin must be at least {MIN_MARGIN} (below 1 the colony overflows the frame), got {self.margin}")
        widest = self.fov_range_deg[1]
        half_vertical = math.radians(widest) / 2.0
        half_fov = min(half_vertical, math.atan(math.tan(half_vertical) * self.width / self.height))
        if self.margin <= math.sin(half_fov):
            # The fitting distance, margin × radius / sin(half fov), would put the camera inside the sphere.
            raise CoralmeterError(
                f"margin {self.margin} with a field of view up to {widest}° puts the camera inside the colony's "
                f"bounding sphere: raise margin above {math.sin(half_fov):.3f} or narrow fov_range_deg"
            )
        if self.lights < 1 and not self.no_rgb:
            raise CoralmeterError(f"lights must be at least 1, got {self.lights}")
        if self.aim_jitter + self.translation >= 1.0:
            # Beyond the bounding radius the coral could leave the frame whatever the distance.
            raise CoralmeterError(
                f"aim_jitter + translation must be below 1 (fractions of the bounding radius), "
                f"got {self.aim_jitter + self.translation}"
            )
        return self

    def to_dict(self) -> dict[str, Any]:
        """The config as JSON-ready values (recorded in transforms.json)."""
        data = asdict(self)
        for key, value in data.items():
            if isinstance(value, tuple):
                data[key] = list(value)
        return data

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "RenderConfig":
        """Inverse of `to_dict`; unknown keys are an error."""
        known = {name for name in cls.__dataclass_fields__}
        unknown = set(data) - known
        if unknown:
            raise CoralmeterError(f"unknown render settings {sorted(unknown)}: choose from {sorted(known)}")
        values = {key: tuple(value) if isinstance(value, list) else value for key, value in data.items()}
        return cls(**values)
