"""Run inside Infinigen's own environment (``make infinigen-env``), not coralmeter's: spawn one
coral from an Infinigen factory and write its raw mesh as PLY.

    INFINIGEN_MINIMAL_INSTALL=True .venv-infinigen/bin/python infinigen_worker.py FACTORY SEED OUT.ply

Imports nothing from coralmeter (whose dependencies clash with Infinigen's pins). The file is
written under a temporary name and renamed, so OUT.ply is complete whenever it exists.
"""

import os
import sys
from pathlib import Path


def main(factory_name: str, seed: int, out: Path) -> None:
    import infinigen_examples

    # Infinigen's gin configs are found relative to the folder that holds infinigen_examples
    os.chdir(Path(infinigen_examples.__file__).parent.parent)
    from infinigen.core import init
    from infinigen.core.util.math import FixedSeed
    import infinigen.assets.objects.corals as corals
    from infinigen.assets.utils.object import obj2trimesh

    init.apply_gin_configs(["infinigen_examples/configs_indoor", "infinigen_examples/configs_nature"],
                           configs=[], overrides=[], skip_unknown=True)
    init.configure_blender()
    with FixedSeed(seed):
        factory = getattr(corals, factory_name)(seed)
        asset = factory.spawn_asset(0)
        factory.finalize_assets(asset)
    mesh = obj2trimesh(asset)
    tmp = out.with_name(f".{out.stem}.{os.getpid()}.tmp.ply")
    mesh.export(tmp)
    os.replace(tmp, out)


if __name__ == "__main__":
    main(sys.argv[1], int(sys.argv[2]), Path(sys.argv[3]))
