"""A map cut into tiles, and the on-disk cache of finished tiles.

**Tiles.** The map's cells (nx × ny, every heading) are cut into squares of ``cells`` × ``cells`` cells (the last
row and column smaller), numbered row by row from the map's first cell (smallest x, then smallest y). A tile is the
unit of work: one task for a worker process or a Dask worker, one file in the cache. Its poses are ordered
(heading, y, x) as the map's arrays, and solved in the same chunks wherever it runs, so a tile's numbers do not
depend on which process, machine or run solved it, nor on ``--jobs``.

**Cache.** A finished tile is written to ``folder/tile-KEY.npz`` atomically (a temporary file renamed into place:
a tile half-written when the process was killed is never read). KEY is the SHA-256 of everything the tile's
numbers depend on: rover-pin's version, the rover (its URDF's SHA-256 and the options that build it), the DEM's
SHA-256, the map's grid and headings, the acceleration, the torque split, the stiffnesses, the traction rule, the
tile size and the tile's cells. A stale tile (any of these changed) has another key, so it is never read; a file
that does not load as a tile of its key is solved again. ``mu`` is not in the key: ``traversable`` is judged from
the tile's fields when the map is put together, so a rerun with another ``--mu`` reuses every tile.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import OptionError
from .fields import _INDICATOR_NAMES, PoseIndicators

MAX_TILE_CELLS = {True: 64, False: 32}
"""The default tile's largest side [cells], for a rigid rover (True: 64 × 64 cells, 32 768 poses at 8 headings, about
4 s on one core) and an articulated one (32 × 32, 8 192 poses, about 7 s batched): small in memory, short enough that
a kill loses little."""
MIN_TILES = 16
"""The default tile size leaves at least about this many tiles in a map (work for every worker), down to 4 cells."""


@dataclass(frozen=True)
class Tile:
    """Cells ``ix`` (x) by ``iy`` (y) of the map, every heading; ``number`` in the plan's order."""

    number: int
    ix: slice
    iy: slice

    @property
    def cells(self) -> int:
        return (self.ix.stop - self.ix.start) * (self.iy.stop - self.iy.start)


def default_tile_cells(nx: int, ny: int, is_rigid: bool) -> int:
    """The default tile side [cells]: at most :data:`MAX_TILE_CELLS`, small enough for about :data:`MIN_TILES`
    tiles, at least 4. A function of the map alone (not of ``--jobs``), so a rerun on another machine keys the same
    tiles."""
    even = math.ceil(math.sqrt(nx * ny / MIN_TILES))
    return int(max(4, min(MAX_TILE_CELLS[bool(is_rigid)], even)))


def check_tile_cells(cells) -> int:
    """A tile side [cells] >= 1 (OptionError otherwise)."""
    if isinstance(cells, bool) or not isinstance(cells, (int, np.integer)) or cells < 1:
        raise OptionError("tile_cells", cells, "must be a whole number of cells >= 1 (a tile is CELLS x CELLS cells)")
    return int(cells)


def plan(nx: int, ny: int, cells: int) -> list[Tile]:
    """The tiles of an nx × ny map, row by row."""
    cells = check_tile_cells(cells)
    tiles = []
    for j in range(0, ny, cells):
        for i in range(0, nx, cells):
            tiles.append(Tile(len(tiles), slice(i, min(i + cells, nx)), slice(j, min(j + cells, ny))))
    return tiles


def tile_poses(tile: Tile, x_m, y_m, yaw_rad) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The tile's poses (x [m], y [m], yaw [rad]), each (headings · cells,), ordered (heading, y, x)."""
    H, Y, X = np.meshgrid(yaw_rad, y_m[tile.iy], x_m[tile.ix], indexing="ij")
    return X.ravel(), Y.ravel(), H.ravel()


def identity_digest(identity: dict) -> str:
    """SHA-256 of a map's identity (the JSON of a dict of plain values and arrays)."""
    def plain(value):
        if isinstance(value, np.ndarray):
            return {"array": hashlib.sha256(np.ascontiguousarray(value, dtype=float).tobytes()).hexdigest(),
                    "shape": list(value.shape)}
        if isinstance(value, dict):
            return {str(k): plain(v) for k, v in value.items()}
        if isinstance(value, (list, tuple)):
            return [plain(v) for v in value]
        if isinstance(value, (np.floating, np.integer)):
            return value.item()
        return value if value is None or isinstance(value, (bool, int, float, str)) else repr(value)

    return hashlib.sha256(json.dumps(plain(identity), sort_keys=True).encode()).hexdigest()


class TileCache:
    """Finished tiles on disk (the module docstring); ``folder`` None: no cache.

    Raises:
        OptionError: ``folder`` is a file, or cannot be made.
    """

    def __init__(self, folder, identity: dict, fresh: bool = False):
        self.folder = None if folder is None else Path(folder)
        self.fresh = bool(fresh)
        self.map_key = identity_digest(identity)
        if self.folder is None:
            return
        if self.folder.exists() and not self.folder.is_dir():
            raise OptionError("cache", str(folder), "is a file; give a folder for the finished tiles (it is made if "
                              "missing)")
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise OptionError("cache", str(folder), f"cannot be made ({e.strerror or type(e).__name__}); give a "
                              "writable folder") from None

    def key(self, tile: Tile) -> str:
        cells = f"{tile.ix.start}:{tile.ix.stop},{tile.iy.start}:{tile.iy.stop}"
        return hashlib.sha256(f"{self.map_key}/{cells}".encode()).hexdigest()

    def path(self, tile: Tile) -> Path | None:
        return None if self.folder is None else self.folder / f"tile-{self.key(tile)}.npz"

    def get(self, tile: Tile, count: int, nw: int) -> PoseIndicators | None:
        """The tile's fields (``count`` poses, ``nw`` wheels) if a finished file of its key is there."""
        path = self.path(tile)
        if path is None or self.fresh or not path.is_file():
            return None
        try:
            with np.load(path, allow_pickle=False) as data:
                if str(data["key"]) != self.key(tile):
                    return None
                values = {name: np.array(data[name]) for name in _INDICATOR_NAMES}
        except Exception:  # noqa: BLE001 - a damaged file (zipfile, numpy, KeyError ...): solved again
            return None
        if any(v.shape[:1] != (count,) for v in values.values()) or values["normal_N"].shape != (count, nw):
            return None
        return PoseIndicators(**values)

    def put(self, tile: Tile, indicators: PoseIndicators) -> None:
        path = self.path(tile)
        if path is None:
            return
        import io

        from ..io import atomic_write_bytes

        buffer = io.BytesIO()
        np.savez(buffer, key=np.array(self.key(tile)),
                 **{name: getattr(indicators, name) for name in _INDICATOR_NAMES})
        atomic_write_bytes(path, buffer.getvalue())
