"""The ``optimiser`` node's parameters: their table and the evolution settings they make."""

from __future__ import annotations

import os
from pathlib import Path as FilePath

from ehpf_ros.learning.clearance import CHECK_MARGIN_M
from ehpf_ros.learning.routes import EvolutionSettings, Mode
from ehpf_ros.nodes.parameters import SCAN_SETTINGS, Setting
from ehpf_ros.nodes.pose_buffer import MAX_EXTRAPOLATION_S

DEFAULT_MEMORY_FILE = '~/.ros/ehpf_ros/optimiser_{world}_{mode}.json'

_DEFAULTS = EvolutionSettings()
SETTINGS = {
    'world': Setting('two_walls', 'world: a name under config/worlds/ or a path to a YAML file '
                     '(only start, goal, bounds, robot radius and sensor range are read)'),
    'odom_frame': Setting('odom', 'frame of the odometry the map is built in and of the routes '
                          'it publishes (the planner\'s odom_frame)'),
    'max_pose_extrapolation_s': Setting(MAX_EXTRAPOLATION_S, "how far beyond the odometry "
                                        "received a scan's pose may be extrapolated when no "
                                        'later odometry comes [s]', 0.0, 1.0),
    **SCAN_SETTINGS,
    'lockstep': Setting(False, 'the simulator runs lockstep: take the scans and the odometry '
                        'reliably, so that the map holds every scan published (one lost would '
                        'change the routes evolved)'),
    'mode': Setting('explore', "route evolution mode: 'explore' (may cross unknown space at "
                    "a price) or 'conservative' (sensed free space only, the paper's)"),
    'memory_file': Setting('', 'path of the memory file; empty means '
                           f'{DEFAULT_MEMORY_FILE} (~ is expanded)'),
    'seed': Setting(0, 'seed of the genetic algorithm (attempt k evolves with seed + k)',
                    0, 2 ** 31 - 1),
    'ga_generations': Setting(_DEFAULTS.generations, 'generations of the genetic algorithm',
                              1, 100000),
    'ga_population': Setting(_DEFAULTS.population, 'routes in the population', 2, 100000),
    'ga_crossover': Setting(_DEFAULTS.crossover_probability,
                            'crossover probability per pair of routes', 0.0, 1.0),
    'ga_mutation': Setting(_DEFAULTS.mutation_rate_per_bit,
                           'mutation rate per bit of a 16-bit gene (the paper: 0.001)',
                           0.0, 1.0),
    'ga_mutation_sigma_m': Setting(_DEFAULTS.mutation_sigma_m,
                                   'Gaussian step of a mutated via point coordinate [m]',
                                   0.001, 1.0),
    'ga_max_via_points': Setting(_DEFAULTS.max_via_points,
                                 'most interior via points of a route', 1, 1000),
    'margin_m': Setting(_DEFAULTS.margin_m, 'preferred clearance of a route beyond the robot '
                        'radius; closer costs extra [m]', 0.0, 2.0),
    'hard_margin_m': Setting(_DEFAULTS.hard_margin_m, 'clearance beyond the robot radius no '
                             'route goes below [m] (the planner\'s hard_margin_m)', 0.0, 2.0),
    'check_margin_m': Setting(CHECK_MARGIN_M, 'clearance beyond the robot radius every '
                              'published route is checked against on the sensed map, as the '
                              'planner checks it, and the least a route keeps through a way '
                              'the robot drove narrower than hard_margin_m (at most '
                              'hard_margin_m) [m]', 0.0, 2.0),
    'unknown_cost_per_m': Setting(_DEFAULTS.unknown_cost_per_m, 'explore: extra cost per metre '
                                  'of unknown space crossed [m of length per m]', 0.0, 1000.0),
    'safety_weight_m2': Setting(_DEFAULTS.safety_weight_m2, "weight of eq. 6's 1 / |r - "
                                'r_obst| per via point [m^2]', 0.0, 100.0),
    'attempts_used': Setting(_DEFAULTS.attempts_used, 'most recent attempts the evolution is '
                             'seeded from', 1, 1000),
    'map_resolution_m': Setting(0.05, 'cell size of the sensed map [m]', 0.01, 1.0),
    'save_every_scans': Setting(20, 'save the memory file after this many integrated scans '
                                '(a kill -9 loses fewer scans of the map than this)', 1,
                                1000000),
    'attempt_data_timeout_s': Setting(2.0, 'wall seconds to wait, after an attempt-ending '
                                      'status, for the path and projected points of its '
                                      'stamp before evolving with what has arrived [s]',
                                      0.0, 3600.0),
}


def default_memory_file(world_name: str, mode: Mode) -> FilePath:
    """Return the default memory file of a world and mode, ~ expanded."""
    return FilePath(os.path.expanduser(
        DEFAULT_MEMORY_FILE.format(world=world_name, mode=mode.value)))


def evolution_settings(value: dict) -> EvolutionSettings:
    """Return the route evolution's settings from the parameters read; refuse inconsistent ones."""
    if value['check_margin_m'] > value['hard_margin_m']:
        raise ValueError(f"parameter check_margin_m ({value['check_margin_m']} m) exceeds "
                         f"hard_margin_m ({value['hard_margin_m']} m)")
    return EvolutionSettings(
        population=value['ga_population'], generations=value['ga_generations'],
        crossover_probability=value['ga_crossover'],
        mutation_rate_per_bit=value['ga_mutation'],
        mutation_sigma_m=value['ga_mutation_sigma_m'],
        max_via_points=value['ga_max_via_points'], margin_m=value['margin_m'],
        hard_margin_m=value['hard_margin_m'], check_margin_m=value['check_margin_m'],
        unknown_cost_per_m=value['unknown_cost_per_m'],
        safety_weight_m2=value['safety_weight_m2'], attempts_used=value['attempts_used'])
