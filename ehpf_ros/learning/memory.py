"""
What the optimiser retains across attempts and restarts, and its memory file.

The file is JSON, tagged ``"format": "ehpf_ros.optimiser_memory"`` with an integer
``"version"``; points are lists of [x, y] in metres, the sensed map is
:meth:`ehpf_ros.learning.sensed_map.SensedMap.to_dict`. Floats are written with Python's shortest
round-trip repr, so a save followed by a load gives back equal arrays, bit for bit (and so the
same evolved route after a restart).

:func:`save_memory` writes atomically: a temporary file in the same folder, flushed and fsynced,
then ``os.replace`` over the old file, so that a crash leaves either the old or the new file.

:func:`load_memory` never raises for a bad file and never lets one be overwritten silently: a
file that cannot be parsed (*corrupt*) or that belongs to another format version, world or mode
(*foreign*) is renamed to ``<name>.corrupt-<UTC timestamp>`` or ``<name>.foreign-<UTC
timestamp>`` beside it, and the returned :class:`MemoryLoad` carries no memory, the new path and
a message saying what happened, for the node to log.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import tempfile
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from ehpf_ros.learning.clearance import HARD_MARGIN_M
from ehpf_ros.learning.evolution import Attempt, EvolvedRoute
from ehpf_ros.learning.routes import Mode
from ehpf_ros.learning.sensed_map import SensedMap

FORMAT_TAG = 'ehpf_ros.optimiser_memory'
FORMAT_VERSION = 1
TIMESTAMP_FORMAT = '%Y%m%dT%H%M%S.%fZ'


class MemoryFileError(ValueError):
    """A memory file's content that cannot be turned into a :class:`Memory`."""


class ForeignMemoryError(MemoryFileError):
    """A well-formed memory file for another format version, world or mode."""


@dataclass
class Memory:
    """
    Everything the optimiser knows: the finished attempts, the one in progress, the map.

    ``status`` is the last attempt status the optimiser saw (free text, e.g. the planner's
    ``goal reached``); ``current`` the attempt in progress, as far as it has been recorded.
    """

    world_name: str
    mode: Mode
    sensed_map: SensedMap
    attempts: list[Attempt] = field(default_factory=list)
    current: Attempt | None = None
    status: str = ''
    last_route: EvolvedRoute | None = None


class MemoryLoad(NamedTuple):
    """The outcome of :func:`load_memory`."""

    memory: Memory | None  # None: start afresh
    message: str  # what happened, for the log
    moved_to: Path | None = None  # where a corrupt or foreign file was moved


# --- to and from plain data ---------------------------------------------------------------------

def _points(value: Any, name: str) -> np.ndarray:
    array = np.asarray(value, dtype=float)
    if array.size == 0:
        return np.zeros((0, 2))
    if array.ndim != 2 or array.shape[1] != 2:
        raise MemoryFileError(f"'{name}' must be a list of [x, y], got shape {array.shape}")
    if not np.all(np.isfinite(array)):
        raise MemoryFileError(f"'{name}' holds non-finite coordinates")
    return array


def _attempt_to_dict(attempt: Attempt) -> dict[str, Any]:
    return {'projected_points': np.asarray(attempt.projected_points, float).tolist(),
            'driven_path': np.asarray(attempt.driven_path, float).tolist(),
            'reached_goal': bool(attempt.reached_goal)}


def _attempt_from_dict(data: dict[str, Any], name: str) -> Attempt:
    if not isinstance(data.get('reached_goal'), bool):
        raise MemoryFileError(f"'{name}.reached_goal' must be true or false")
    return Attempt(_points(data['projected_points'], f'{name}.projected_points'),
                   _points(data['driven_path'], f'{name}.driven_path'),
                   data['reached_goal'])


def _route_to_dict(route: EvolvedRoute) -> dict[str, Any]:
    return {'via_points': np.asarray(route.via_points, float).tolist(),
            'length_m': float(route.length_m), 'cost': float(route.cost),
            'crosses_unknown_m': float(route.crosses_unknown_m),
            'hard_margin_m': float(route.hard_margin_m)}


def _route_from_dict(data: dict[str, Any]) -> EvolvedRoute:
    figures = [float(data[k]) for k in ('length_m', 'cost', 'crosses_unknown_m')]
    if not all(math.isfinite(v) for v in figures):
        raise MemoryFileError("'last_route' holds non-finite figures")
    # A route written before its margin was kept was held to the default hard margin.
    margin = float(data.get('hard_margin_m', HARD_MARGIN_M))
    if not math.isfinite(margin):
        raise MemoryFileError("'last_route.hard_margin_m' is not finite")
    return EvolvedRoute(_points(data['via_points'], 'last_route.via_points'), *figures, margin)


def memory_to_dict(memory: Memory) -> dict[str, Any]:
    """Return the JSON-ready dict of a memory, format tag and version first."""
    return {
        'format': FORMAT_TAG,
        'version': FORMAT_VERSION,
        'world': memory.world_name,
        'mode': memory.mode.value,
        'status': memory.status,
        'attempts': [_attempt_to_dict(a) for a in memory.attempts],
        'current': None if memory.current is None else _attempt_to_dict(memory.current),
        'last_route': None if memory.last_route is None else _route_to_dict(memory.last_route),
        'sensed_map': memory.sensed_map.to_dict(),
    }


def memory_from_dict(data: Any, world_name: str | None = None,
                     mode: Mode | str | None = None) -> Memory:
    """
    Rebuild a memory from :func:`memory_to_dict`.

    Raises :class:`ForeignMemoryError` for another format, version, world (when
    ``world_name`` is given) or mode (when ``mode`` is given), and :class:`MemoryFileError`
    for anything malformed.
    """
    if not isinstance(data, dict):
        raise MemoryFileError(f'the top level is a {type(data).__name__}, not an object')
    if data.get('format') != FORMAT_TAG:
        raise ForeignMemoryError(f"format tag {data.get('format')!r}, expected '{FORMAT_TAG}'")
    if data.get('version') != FORMAT_VERSION:
        raise ForeignMemoryError(f"format version {data.get('version')!r}, this build reads "
                                 f'{FORMAT_VERSION}')
    if world_name is not None and data.get('world') != world_name:
        raise ForeignMemoryError(f"it is for world {data.get('world')!r}, not '{world_name}'")
    try:
        stored_mode = Mode.parse(data['mode'])
    except (KeyError, ValueError) as error:
        raise MemoryFileError(f'bad mode: {error}') from error
    if mode is not None and stored_mode is not Mode.parse(mode):
        raise ForeignMemoryError(f"it is for mode '{stored_mode.value}', not "
                                 f"'{Mode.parse(mode).value}'")
    try:
        if not isinstance(data['world'], str) or not isinstance(data['status'], str):
            raise MemoryFileError("'world' and 'status' must be strings")
        if not isinstance(data['attempts'], list):
            raise MemoryFileError("'attempts' must be a list")
        attempts = [_attempt_from_dict(a, f'attempts[{i}]')
                    for i, a in enumerate(data['attempts'])]
        current = (None if data['current'] is None
                   else _attempt_from_dict(data['current'], 'current'))
        last_route = None if data['last_route'] is None else _route_from_dict(data['last_route'])
        sensed_map = SensedMap.from_dict(data['sensed_map'])
    except MemoryFileError:
        raise
    except (KeyError, TypeError, ValueError, AttributeError) as error:
        raise MemoryFileError(f'malformed content: {error!r}') from error
    return Memory(world_name=data['world'], mode=stored_mode, sensed_map=sensed_map,
                  attempts=attempts, current=current, status=data['status'],
                  last_route=last_route)


# --- the file -----------------------------------------------------------------------------------

def save_memory(memory: Memory, path: str | Path) -> Path:
    """Write the memory to ``path`` atomically (temp file, fsync, os.replace); return it."""
    text = json.dumps(memory_to_dict(memory), allow_nan=False, separators=(',', ':'))
    return write_atomically(path, text)


def write_atomically(path: str | Path, text: str) -> Path:
    """
    Write ``text`` to ``path`` through a temp file, fsync and os.replace; return the path.

    A crash leaves the old file or the new one, never a part of it.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    handle = tempfile.NamedTemporaryFile('w', encoding='utf-8', dir=path.parent,
                                         prefix=f'.{path.name}.', suffix='.tmp', delete=False)
    try:
        with handle:
            handle.write(text)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(handle.name, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(handle.name)
        raise
    _fsync_folder(path.parent)
    return path


def load_memory(path: str | Path, world_name: str | None = None,
                mode: Mode | str | None = None) -> MemoryLoad:
    """
    Read the memory file at ``path``; a corrupt or foreign file is moved aside and reported.

    Returns :class:`MemoryLoad`: the memory and a message when it loaded; ``None``, a message
    and no path when there is no file; ``None``, a message and the new path of the file when it
    was corrupt (unreadable, not JSON, malformed) or foreign (another format version, or,
    when given, another ``world_name`` or ``mode``).
    """
    path = Path(path)
    if not path.exists():
        return MemoryLoad(None, f'no memory file at {path}: starting afresh')
    try:
        data = json.loads(path.read_text(encoding='utf-8'))
        memory = memory_from_dict(data, world_name, mode)
    except ForeignMemoryError as error:
        moved = _move_aside(path, 'foreign')
        return MemoryLoad(None, f'memory file {path} is foreign ({error}); moved it to '
                          f'{moved} and starting afresh', moved)
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, MemoryFileError) as error:
        moved = _move_aside(path, 'corrupt')
        return MemoryLoad(None, f'memory file {path} is corrupt ({error}); moved it to '
                          f'{moved} and starting afresh', moved)
    return MemoryLoad(memory, f"loaded memory file {path}: world '{memory.world_name}', "
                      f"mode '{memory.mode.value}', {len(memory.attempts)} finished attempts")


def _move_aside(path: Path, reason: str) -> Path:
    """Rename ``path`` to ``<name>.<reason>-<UTC timestamp>`` (never over an existing file)."""
    stamp = datetime.now(timezone.utc).strftime(TIMESTAMP_FORMAT)
    target = path.with_name(f'{path.name}.{reason}-{stamp}')
    counter = 1
    while target.exists():
        target = path.with_name(f'{path.name}.{reason}-{stamp}-{counter}')
        counter += 1
    os.replace(path, target)
    _fsync_folder(path.parent)
    return target


def _fsync_folder(folder: Path):
    """Make a rename durable; some file systems cannot open a folder, which is harmless."""
    try:
        descriptor = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(descriptor)
    except OSError:
        pass
    finally:
        os.close(descriptor)


def move_aside(path: str | Path, reason: str) -> Path:
    """Rename a file to ``<name>.<reason>-<UTC timestamp>`` beside it; return the new path."""
    return _move_aside(Path(path), reason)
