#!/usr/bin/env python3
"""
Write the shipped office map: a 400 x 400 cell, 0.05 m map_server map (PNG and YAML).

A floor of 20 m x 20 m as a map_server map would show it: unknown grey beyond the outer walls,
a corridor across the middle, four rooms on each side with a door each onto it, desks in some
rooms and a square pillar in the corridor. The image is drawn in map cells (row 0 at the
bottom, as the grid is), then flipped to image rows (row 0 at the top) and saved as a PNG, which
map_server reads as it reads a PGM and which keeps the file small.

    .venv/bin/python tools/office_map.py            # rewrite config/worlds/maps/office.*
    .venv/bin/python tools/office_map.py --check    # exit 1 if the shipped files differ
"""

from __future__ import annotations

import argparse
import io
import sys
from pathlib import Path

import numpy as np
from PIL import Image

MAPS = Path(__file__).resolve().parent.parent / 'config' / 'worlds' / 'maps'
SIZE_CELLS = 400  # cells a side
RESOLUTION_M = 0.05  # [m/cell]
ORIGIN = (-2.0, -1.0, 0.0)  # x [m], y [m], yaw [rad] of the lower-left cell corner
FREE_SHADE, OCCUPIED_SHADE, UNKNOWN_SHADE = 254, 0, 205  # what map_saver writes
WALL_CELLS = 3  # walls are 0.15 m thick
MARGIN_CELLS = 4  # unknown cells beyond the outer walls
CORRIDOR_ROWS = (180, 220)  # the corridor's free rows [first, last)
ROOM_WALL_COLS = (100, 200, 300)  # columns where the walls between rooms begin
DOOR_CELLS = 20  # doors are 1 m wide
# Door column (its first free column) of each room below and above the corridor, left to right.
DOORS_BELOW = (60, 140, 230, 340)
DOORS_ABOVE = (20, 160, 260, 330)
# Desks and the pillar: first row, first column, rows, columns.
BLOCKS = ((40, 30, 14, 30), (120, 240, 30, 14), (300, 120, 14, 40), (260, 320, 40, 14),
          (194, 250, 12, 12))
MAP_YAML = f"""image: office.png
mode: trinary
resolution: {RESOLUTION_M}
origin: [{ORIGIN[0]}, {ORIGIN[1]}, {ORIGIN[2]}]
negate: 0
occupied_thresh: 0.65
free_thresh: 0.196
"""


def office_cells() -> np.ndarray:
    """Return the office's pixel shades (rows, cols), map row 0 (the bottom) first."""
    shade = np.full((SIZE_CELLS, SIZE_CELLS), UNKNOWN_SHADE, dtype=np.uint8)
    inner = slice(MARGIN_CELLS, SIZE_CELLS - MARGIN_CELLS)
    shade[inner, inner] = OCCUPIED_SHADE
    room = slice(MARGIN_CELLS + WALL_CELLS, SIZE_CELLS - MARGIN_CELLS - WALL_CELLS)
    shade[room, room] = FREE_SHADE
    low, high = CORRIDOR_ROWS
    for first in (low - WALL_CELLS, high):
        shade[first:first + WALL_CELLS, room] = OCCUPIED_SHADE
    for col in ROOM_WALL_COLS:
        shade[room, col:col + WALL_CELLS] = OCCUPIED_SHADE
    shade[low:high, room] = FREE_SHADE  # the corridor runs between the room walls
    for doors, row in ((DOORS_BELOW, low - WALL_CELLS), (DOORS_ABOVE, high)):
        for col in doors:
            shade[row:row + WALL_CELLS, col:col + DOOR_CELLS] = FREE_SHADE
    for row, col, rows, cols in BLOCKS:
        shade[row:row + rows, col:col + cols] = OCCUPIED_SHADE
    return shade


def png_bytes() -> bytes:
    """Return the office map as PNG bytes, image row 0 at the top."""
    buffer = io.BytesIO()
    Image.fromarray(office_cells()[::-1], mode='L').save(buffer, format='PNG', optimize=True)
    return buffer.getvalue()


def main(argv=None) -> int:
    """Write the office map, or with --check compare it with the shipped one."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--check', action='store_true', help='compare, do not write')
    args = parser.parse_args(argv)
    png, yaml_path, png_path = png_bytes(), MAPS / 'office.yaml', MAPS / 'office.png'
    if args.check:
        same = (yaml_path.read_text() == MAP_YAML
                and np.array_equal(np.asarray(Image.open(png_path)),
                                   np.asarray(Image.open(io.BytesIO(png)))))
        print('office map up to date' if same else 'office map differs: run tools/office_map.py')
        return 0 if same else 1
    MAPS.mkdir(parents=True, exist_ok=True)
    yaml_path.write_text(MAP_YAML)
    png_path.write_bytes(png)
    print(f'wrote {yaml_path} and {png_path} ({len(png)} bytes)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
