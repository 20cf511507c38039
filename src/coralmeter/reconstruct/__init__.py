"""Photos → scene: cameras (structure from motion), masks, depth (multi-view stereo), scale.

``coralmeter reconstruct PHOTOS --out SCENE`` turns a folder of photographs of one colony into
an ordinary scene folder (``transforms.json``, ``images/``, ``masks/``, ``depth/``), so every
extractor and ``predict`` read it unchanged. Modules:

- ``photos``: reading a photo folder (EXIF intrinsics) and writing one from a rendered scene.
- ``sfm``: cameras with COLMAP through pycolmap, converted to the scene's axes.
- ``masks``: user masks, uniform backdrops, or GrabCut seeded from the colony's SfM points.
- ``mvs``: plane-sweep stereo with normalised cross-correlation, geometric consistency filter.
- ``scale``: an ArUco marker of known size, or a known largest dimension.
- ``pipeline``: the whole path, written atomically.

pycolmap and OpenCV are imported only where they are used (``pip install "coralmeter[photos]"``).
"""
