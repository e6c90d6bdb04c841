"""
The optimiser's memory and its file: loaded once, saved when due, its status text.

The memory's ``status`` text records the last attempt end handled, as ``<state> attempt <k> at
<stamp> s`` (followed by ``, evolving its route`` until that route is evolved): a status for
attempt k or earlier at that stamp or later repeats it; one with an earlier stamp or a lower
attempt number means a new run (the whole system restarted), whose attempts are added to the
same memory.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import NamedTuple

from ehpf_ros.learning.memory import load_memory, Memory, MemoryLoad, move_aside, save_memory
from ehpf_ros.learning.routes import Mode
from ehpf_ros.learning.sensed_map import SensedMap
from ehpf_ros.planning.status import PlannerState, PlannerStatus

NANOSECONDS_PER_SECOND = 1_000_000_000
EVOLVING = ', evolving its route'  # ends the status text while that route is not evolved
STATUS_RECORD = re.compile(r'^(?P<state>\w+) attempt (?P<attempt>\d+) at '
                           r'(?P<sec>\d+)\.(?P<nanosec>\d{9}) s'
                           f'(?P<evolving>{re.escape(EVOLVING)})?$')


class StatusRecord(NamedTuple):
    """An attempt end as the memory's status text records it (the module docstring)."""

    state: PlannerState
    attempt: int
    stamp_ns: int
    evolving: bool  # recorded, but its route not evolved yet


def status_record(status: PlannerStatus, stamp_ns: int, evolving: bool = False) -> str:
    """Return the memory's status text of a handled attempt end (the module docstring)."""
    sec, nanosec = divmod(stamp_ns, NANOSECONDS_PER_SECOND)
    return (f'{status.state.value} attempt {status.attempt} at {sec}.{nanosec:09d} s'
            + (EVOLVING if evolving else ''))


def parse_status_record(text: str) -> StatusRecord | None:
    """Return the attempt end of a :func:`status_record` text, None for other text."""
    match = STATUS_RECORD.match(text)
    if match is None:
        return None
    try:
        state = PlannerState(match['state'])
    except ValueError:
        return None
    return StatusRecord(state, int(match['attempt']),
                        int(match['sec']) * NANOSECONDS_PER_SECOND + int(match['nanosec']),
                        match['evolving'] is not None)


class MemoryKeeper:
    """The memory of one world and mode, from its file; knows whether it changed since saved."""

    def __init__(self, path: Path, world_name: str, mode: Mode, empty_map: SensedMap):
        self.path = path
        loaded = load_memory(path, world_name, mode)
        # What loading said, in order (the last is the outcome): the file's load, then the move
        # aside of a file whose map has other cells than ``empty_map``.
        self.loads: list[MemoryLoad] = [loaded]
        memory = loaded.memory
        if memory is not None and not memory.sensed_map.same_geometry(empty_map):
            grid = memory.sensed_map.grid
            moved = move_aside(path, 'foreign')
            message = (f'memory file {path} holds a map of {grid.shape} cells of '
                       f'{grid.resolution} m from {tuple(grid.origin)}, not '
                       f'{empty_map.grid.shape} of {empty_map.grid.resolution} m from '
                       f'{tuple(empty_map.grid.origin)}; moved it to {moved} and starting '
                       'afresh')
            self.loads.append(loaded._replace(memory=None, message=message, moved_to=moved))
            memory = None
        if memory is None:
            memory = Memory(world_name=world_name, mode=mode, sensed_map=empty_map)
        self.memory = memory
        self.dirty = False  # changed since the last save

    def save(self):
        """Write the memory file atomically now; raise OSError if that fails."""
        save_memory(self.memory, self.path)
        self.dirty = False
