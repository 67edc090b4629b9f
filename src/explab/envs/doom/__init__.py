"""The ``vizdoom:`` suite, ViZDoom's MyWayHome: the WAD and its variants (``wad``), the map's
geometry and the probe (``udmf``), the engine process's install check and reaper
(``engine``), the env (``env``), and the suite with its ``vizdoom.`` section (``suite``).
``explab.envs.vizdoom``, its old single module, is this package (``registry.MOVED_MODULES``)."""

from explab.envs.doom.engine import INSTALL, require_vizdoom
from explab.envs.doom.env import ACTIONS, RESOLUTIONS, BoxFilter, VizDoomEnv, box_weights
from explab.envs.doom.suite import VizDoomConfig, VizDoomSuite
from explab.envs.doom.udmf import (
    MapGeometry,
    make_probe,
    map_geometry,
    parse_udmf,
    raster_map,
    spawn_spots,
)
from explab.envs.doom.wad import (
    GOAL,
    VARIANTS,
    Variant,
    WadError,
    cache_dir,
    locate,
    patch_behavior,
    patch_wad,
    read_lumps,
    source_wad,
    variant_wad,
)
from explab.envs.vector import pin_to_core, process_index, unpin

__all__ = ["ACTIONS", "GOAL", "INSTALL", "RESOLUTIONS", "VARIANTS", "BoxFilter", "MapGeometry", "Variant",
           "VizDoomConfig", "VizDoomEnv", "VizDoomSuite", "WadError", "box_weights", "cache_dir", "locate",
           "make_probe", "map_geometry", "parse_udmf", "patch_behavior", "patch_wad", "pin_to_core",
           "process_index", "raster_map", "read_lumps", "require_vizdoom", "source_wad", "spawn_spots", "unpin",
           "variant_wad"]
