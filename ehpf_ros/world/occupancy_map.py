"""
Occupancy maps as map_server saves them, read as nav2_map_server reads them, turned into walls.

A map is a YAML file (``image``, ``resolution``, ``origin: [x, y, yaw]``, ``negate``,
``occupied_thresh``, ``free_thresh``, optional ``mode``: trinary, scale or raw) beside a PGM or
PNG image. :func:`load_occupancy_map` gives every cell the value nav2_map_server's
``loadMapFromFile`` gives it (0 free, 100 occupied, -1 unknown, 1 to 99 in scale mode, the raw
value in raw mode): the shade of a pixel is the mean of its red, green and blue channels (and, in
trinary mode, of its alpha) over the largest value; ``occ`` is ``1 - shade``, or ``shade`` when
``negate``; a cell is occupied where ``occupied_thresh < occ``, free where ``occ < free_thresh``.
Image row 0 is the top of the map; ``cells`` puts row 0 at the bottom (``origin``), as the
OccupancyGrid message does.

:func:`wall_strips` turns the occupied cells (value 100, what Nav2's static layer takes as lethal)
into few walls: runs of cells along each row, runs of the same columns in neighbouring rows
merged into rectangles, and each rectangle cut along its longer side into strips one cell wide.
A strip is a wall capsule whose centre line joins its end cells' centres and whose half-width is
half a cell, so that it covers the strip's cells but for their outer corners (at most
(sqrt 2 - 1) / 2 of a cell off). Unknown cells are no walls.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image
import yaml

OCCUPIED = 100  # cell value of an occupied cell (nav2_util OCC_GRID_OCCUPIED)
FREE = 0  # cell value of a free cell
UNKNOWN = -1  # cell value of an unknown cell
MAX_CELLS = 4_000_000  # most cells of a map: 2000 x 2000, a world's largest bounds at 5 cm
REQUIRED_MAP_KEYS = ('image', 'resolution', 'origin', 'negate', 'occupied_thresh', 'free_thresh')
EIGHT_BIT_MAX = 255.0  # largest channel value of an 8-bit image
SIXTEEN_BIT_MAX = 65535.0  # largest channel value of a 16-bit image


class MapError(ValueError):
    """A map YAML or image that cannot be read as map_server reads it; the message says why."""


class MapMode(Enum):
    """How pixel shades become cell values (map_server's ``mode``)."""

    TRINARY = 'trinary'
    SCALE = 'scale'
    RAW = 'raw'


@dataclass(frozen=True)
class OccupancyMap:
    """An occupancy grid: cell values (rows, cols), row 0 at the origin, and where it lies."""

    cells: np.ndarray  # int8 (rows, cols): 0 free, 100 occupied, -1 unknown; row 0 at the origin
    resolution_m: float  # [m] side of a cell
    origin: tuple[float, float, float]  # x [m], y [m], yaw [rad] of the lower-left cell corner
    source: str = ''  # the map YAML it was read from

    def corners(self) -> np.ndarray:
        """Return the (4, 2) world corners [m] of the map's area."""
        rows, cols = self.cells.shape
        local = np.array([[0, 0], [cols, 0], [cols, rows], [0, rows]], float) * self.resolution_m
        return to_world(local, self.origin)


def to_world(local_xy: np.ndarray, origin) -> np.ndarray:
    """Return map-frame points (x right, y up from the lower-left corner) in the world [m]."""
    x0, y0, yaw = origin
    c, s = math.cos(yaw), math.sin(yaw)
    p = np.asarray(local_xy, float).reshape(-1, 2)
    return np.column_stack([x0 + c * p[:, 0] - s * p[:, 1], y0 + s * p[:, 0] + c * p[:, 1]])


def load_occupancy_map(path: str | Path) -> OccupancyMap:
    """Read a map_server map YAML and its image into cell values, as nav2_map_server does."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except (OSError, ValueError, yaml.YAMLError) as error:  # ValueError: a NUL in the path
        raise MapError(f'{path}: cannot read the map YAML: {error}') from error
    if not isinstance(data, dict):
        raise MapError(f'{path}: a map YAML must be a mapping, got {type(data).__name__}')
    missing = [key for key in REQUIRED_MAP_KEYS if key not in data]
    if missing:
        raise MapError(f'{path}: missing key(s) {missing}')
    resolution = _number(path, 'resolution', data['resolution'])
    if resolution <= 0.0:
        raise MapError(f"{path}: key 'resolution' must be positive, got {resolution:g}")
    origin = data['origin']
    if not isinstance(origin, list) or len(origin) != 3:
        raise MapError(f"{path}: key 'origin' must be [x, y, yaw], got {origin!r}")
    origin = tuple(_number(path, 'origin', v) for v in origin)
    free = _number(path, 'free_thresh', data['free_thresh'])
    occupied = _number(path, 'occupied_thresh', data['occupied_thresh'])
    if not 0.0 <= free < occupied <= 1.0:
        raise MapError(f'{path}: need 0 <= free_thresh < occupied_thresh <= 1, got free_thresh '
                       f'{free:g} and occupied_thresh {occupied:g}')
    negate = data['negate']
    if isinstance(negate, bool) or negate in (0, 1):
        negate = bool(negate)
    else:
        raise MapError(f"{path}: key 'negate' must be 0, 1, true or false, got {negate!r}")
    try:
        mode = MapMode(data.get('mode', MapMode.TRINARY.value))
    except ValueError:
        raise MapError(f"{path}: key 'mode' must be one of {[m.value for m in MapMode]}, got "
                       f"{data.get('mode')!r}") from None
    image = data['image']
    if not isinstance(image, str) or not image:
        raise MapError(f"{path}: key 'image' must be a file name, got {image!r}")
    image_path = path.parent / image  # an absolute image path stays as it is
    shade, alpha, has_alpha = read_shades(image_path, mode)
    cells = cell_values(shade, alpha, has_alpha, mode, negate, free, occupied)
    return OccupancyMap(np.ascontiguousarray(cells[::-1]), resolution, origin, str(path))


def read_shades(image_path: Path, mode: MapMode) -> tuple[np.ndarray, np.ndarray, bool]:
    """
    Return each pixel's shade (0 black to 1 white), its alpha (1 opaque), and whether any.

    The shade is the mean of red, green and blue, and in trinary mode of the alpha too where
    the image has an alpha channel, over the largest channel value (map_server's ``shade``).
    Arrays are (rows, cols), image row 0 (the top) first.
    """
    try:
        with Image.open(image_path) as opened:
            opened.load()
            image = opened.copy()
    except (OSError, ValueError, SyntaxError) as error:  # Pillow's decoders raise all three
        raise MapError(f'{image_path}: cannot read the map image: {error}') from error
    if image.width * image.height > MAX_CELLS:
        raise MapError(f'{image_path}: {image.width} x {image.height} pixels, more than '
                       f'{MAX_CELLS} cells')
    if image.mode in ('I;16', 'I;16B', 'I;16L', 'I'):
        grey = np.asarray(image, dtype=float) / SIXTEEN_BIT_MAX
        return grey, np.ones_like(grey), False
    if image.mode == 'P':
        image = image.convert('RGBA' if 'transparency' in image.info else 'RGB')
    elif image.mode not in ('L', 'LA', 'RGB', 'RGBA'):
        image = image.convert('RGBA' if image.mode.endswith('A') else 'RGB')
    pixels = np.asarray(image, dtype=float).reshape(image.height, image.width, -1)
    pixels /= EIGHT_BIT_MAX
    has_alpha = image.mode in ('LA', 'RGBA')
    colour = pixels[..., :-1] if has_alpha else pixels
    alpha = pixels[..., -1] if has_alpha else np.ones(pixels.shape[:2])
    # A grey value counts three times, as map_server reads red, green and blue from it.
    rgb_sum = colour.sum(axis=-1) * (3.0 if colour.shape[-1] == 1 else 1.0)
    if mode is MapMode.TRINARY and has_alpha:
        return (rgb_sum + alpha) / 4.0, alpha, True
    return rgb_sum / 3.0, alpha, has_alpha


def cell_values(shade: np.ndarray, alpha: np.ndarray, has_alpha: bool, mode: MapMode,
                negate: bool, free_thresh: float, occupied_thresh: float) -> np.ndarray:
    """Return map_server's int8 cell values of the pixel shades (image row order kept)."""
    occ = shade if negate else 1.0 - shade
    if mode is MapMode.RAW:
        raw = np.round(shade * EIGHT_BIT_MAX)
        return np.where((raw >= FREE) & (raw <= OCCUPIED), raw, UNKNOWN).astype(np.int8)
    scaled = np.rint((occ - free_thresh) / (occupied_thresh - free_thresh) * OCCUPIED)
    between = scaled if mode is MapMode.SCALE else np.full(occ.shape, UNKNOWN)
    cells = np.where(occupied_thresh < occ, OCCUPIED, np.where(occ < free_thresh, FREE, between))
    if mode is MapMode.SCALE and has_alpha:
        cells = np.where(alpha < 1.0, UNKNOWN, cells)
    return cells.astype(np.int8)


def wall_strips(occupancy: OccupancyMap) -> tuple[np.ndarray, float]:
    """
    Return the occupied cells as (N, 4) wall centre lines x1, y1, x2, y2 [m] and their half-width.

    Occupied cells are merged into rectangles (row runs with the same columns in consecutive
    rows), each rectangle cut into strips one cell wide along its longer side; a strip's centre
    line joins its end cells' centres (the two ends coincide for a single cell).
    """
    rows, cols, height = occupied_rectangles(occupancy.cells == OCCUPIED)
    first, last = cols[:, 0], cols[:, 1]
    width = last - first + 1
    across = width >= height  # strips along x (one per row) where the rectangle is wide
    pieces = []
    for horizontal in (True, False):
        pick = across == horizontal
        count = np.where(horizontal, height, width)[pick]
        k = np.repeat(np.arange(pick.sum()), count)
        offset = np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count)
        r0, c0, c1 = rows[pick][k], first[pick][k], last[pick][k]
        h = height[pick][k]
        if horizontal:
            ends = np.column_stack([c0, r0 + offset, c1, r0 + offset])
        else:
            ends = np.column_stack([c0 + offset, r0, c0 + offset, r0 + h - 1])
        pieces.append(ends)
    cell_ends = np.vstack(pieces).astype(float) + 0.5  # cell centres, in cells from the origin
    local = cell_ends.reshape(-1, 2) * occupancy.resolution_m
    world = to_world(local, occupancy.origin).reshape(-1, 4)
    return world, occupancy.resolution_m / 2.0


def occupied_rectangles(occupied: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """
    Return rectangles covering the True cells: bottom row, (first, last) column, row count.

    Row runs are found with numpy; a run with the same columns as a run in the row below joins
    its rectangle. Each True cell lies in exactly one rectangle.
    """
    padded = np.pad(np.asarray(occupied, bool), ((0, 0), (1, 1))).astype(np.int8)
    change = np.diff(padded, axis=1)
    start_row, start_col = np.nonzero(change == 1)
    _, end_col = np.nonzero(change == -1)  # same row order: a run ends where the next begins
    end_col = end_col - 1
    # Group runs by columns; within a group, consecutive rows continue one rectangle.
    order = np.lexsort((start_row, end_col, start_col))
    r, c0, c1 = start_row[order], start_col[order], end_col[order]
    new = np.ones(len(r), dtype=bool)
    new[1:] = (c0[1:] != c0[:-1]) | (c1[1:] != c1[:-1]) | (r[1:] != r[:-1] + 1)
    begins = np.flatnonzero(new)
    height = np.diff(np.append(begins, len(r)))
    return r[begins], np.column_stack([c0[begins], c1[begins]]), height


def _number(path: Path, key: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise MapError(f"{path}: key '{key}' must be a finite number, got {value!r}")
    return float(value)
