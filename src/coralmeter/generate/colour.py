"""Per-vertex colours for procedural corals: a living-coral palette, mottling, dark cavities.

Colour carries the texture that photo-consistency and learned point maps lock on to, so it
varies at several scales: the colony's hue, patchy mottling, lighter or differently coloured
tips (convex parts), and shading in the pits and grooves (concave parts).
"""

from __future__ import annotations

import numpy as np

from coralmeter.generate.field import Field, WaveNoise

PALETTES: dict[str, tuple[tuple[int, int, int], tuple[int, int, int], tuple[int, int, int]]] = {
    # name: (base, mottle, tips), sRGB; from photographs of living colonies.
    "tan": ((156, 118, 78), (186, 150, 104), (214, 190, 150)),
    "chocolate": ((104, 72, 50), (132, 96, 64), (170, 140, 104)),
    "olive": ((112, 118, 64), (146, 150, 88), (184, 186, 128)),
    "cream": ((206, 186, 132), (226, 210, 160), (240, 232, 200)),
    "purple": ((128, 78, 110), (160, 104, 140), (204, 150, 190)),
    "blue_tip": ((128, 108, 84), (150, 130, 100), (110, 150, 210)),
    "green": ((86, 140, 78), (120, 170, 90), (176, 210, 120)),
    "rust": ((146, 80, 56), (176, 110, 80), (210, 160, 120)),
    "pink": ((196, 120, 130), (214, 150, 156), (236, 196, 200)),
    "grey_green": ((118, 128, 112), (140, 150, 128), (176, 186, 164)),
}


def vertex_colours(rng: np.random.Generator, vertices: np.ndarray, field: Field, palette: str) -> np.ndarray:
    """RGBA colours (N, 4) uint8 for mesh ``vertices`` (N, 3) on the zero level of ``field``.

    Args:
        rng: source of the mottling pattern and speckle.
        vertices: vertex positions in the field's coordinates.
        field: the coral's field; its blurred value tells concave (negative) from convex.
        palette: a key of ``PALETTES``.
    """
    base, mottle, tips = (np.array(c, float) / 255.0 for c in PALETTES[palette])
    size = float(np.ptp(vertices, axis=0).max())
    patches = WaveNoise(rng, 0.25 * size, waves=12, spread=0.4)(vertices)
    mottling = _smoothstep(-0.8, 0.8, patches)[:, None]
    colour = (1.0 - mottling) * base + mottling * mottle
    sigma_cells = 1.5
    # The blurred signed distance at a surface point is about 0 on a flat patch, negative in
    # a pit or groove (more solid around) and positive on a tip.
    shape = field.sample(vertices, sigma_cells) / (sigma_cells * field.grid.spacing)
    tip = _smoothstep(0.05, 0.5, shape)[:, None]
    colour = (1.0 - tip) * colour + tip * tips
    shade = np.clip(1.0 + 1.2 * np.minimum(shape, 0.0), 0.35, 1.0)
    height = (vertices[:, 2] - vertices[:, 2].min()) / max(float(np.ptp(vertices[:, 2])), 1e-9)
    shade *= 0.7 + 0.3 * np.sqrt(height)
    colour = colour * shade[:, None] * rng.uniform(0.92, 1.08, size=(len(vertices), 1))
    rgb = np.clip(np.round(255.0 * colour), 0, 255).astype(np.uint8)
    return np.concatenate([rgb, np.full((len(vertices), 1), 255, np.uint8)], axis=1)


def _smoothstep(lower: float, upper: float, value: np.ndarray) -> np.ndarray:
    t = np.clip((value - lower) / (upper - lower), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)
