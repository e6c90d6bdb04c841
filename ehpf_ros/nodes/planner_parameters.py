"""The ``planner`` node's parameters: their table, what they configure, how they must agree."""

from __future__ import annotations

from ehpf_ros.learning.clearance import CHECK_MARGIN_M, HARD_MARGIN_M, WALL_MARGIN_M
from ehpf_ros.learning.routes import Mode
from ehpf_ros.nodes.parameters import SCAN_SETTINGS, Setting
from ehpf_ros.nodes.pose_buffer import MAX_EXTRAPOLATION_S
from ehpf_ros.planning.control import ControllerConfig
from ehpf_ros.planning.exploring import BACK_MARGIN_M, DEARER_M, HORIZON, SWITCH_MARGIN_M
from ehpf_ros.planning.local_planner import PlannerConfig
from ehpf_ros.planning.navigator import (EXPLORE_BUDGET, GOAL_TOLERANCE_M, MAX_BETS,
                                         NavigatorConfig, PROGRESS_TIMEOUT_S)
from ehpf_ros.planning.projection import GAConfig

ODOM_TIMEOUT_S = 0.5  # [s] default of odom_timeout_s
_GA = GAConfig()
_CONTROL = ControllerConfig()

SETTINGS = {
    'world': Setting('two_walls', 'world whose goal, robot radius, sensor and bounds the planner '
                     'takes (never its walls): a name under config/worlds/ or a YAML path'),
    'odom_frame': Setting('odom', 'frame of the odometry it plans with, of goal_pose and of '
                          'everything it publishes; the world file\'s goal is taken in it'),
    'max_pose_extrapolation_s': Setting(MAX_EXTRAPOLATION_S, "how far beyond the odometry "
                                        "received a scan's pose may be extrapolated, once it "
                                        'has waited for odometry of its instant [s]', 0.0,
                                        1.0),
    'odom_timeout_s': Setting(ODOM_TIMEOUT_S, 'a scan stamped this much later than the newest '
                              'odometry stops the robot: the odometry is stale [s]', 0.01,
                              3600.0),
    **SCAN_SETTINGS,
    'attempts': Setting(3, 'attempts in all; after reaching the goal the world is reset and the '
                        'next attempt follows the evolved route', 1, 1000),
    'first_attempt': Setting(1, 'number of the first attempt this planner runs (at most '
                             'attempts): a planner restarted in the middle of a run goes on '
                             'counting from the attempt it takes over, as the optimiser counts '
                             'them', 1, 1000),
    'lockstep': Setting(False, 'the simulator runs lockstep: take the scans (it waits for the '
                        'answer to each) and the odometry reliably, and between attempts hold '
                        'the scans unanswered so that its time stands still'),
    'goal_tolerance_m': Setting(GOAL_TOLERANCE_M, 'distance to the goal at which it counts as '
                                'reached [m]', 0.01, 2.0),
    'max_linear_speed_mps': Setting(_CONTROL.max_linear_mps, 'largest forward speed commanded '
                                    '[m/s]', 0.01, 5.0),
    'max_angular_speed_radps': Setting(_CONTROL.max_angular_radps, 'largest turn rate '
                                       'commanded [rad/s]', 0.05, 10.0),
    'lookahead_m': Setting(_CONTROL.lookahead_m, 'pure pursuit look-ahead distance [m]', 0.02,
                           2.0),
    'replan_dearer_m': Setting(DEARER_M, 'exploring, a new local field is solved once the '
                               'returns seen since q_p was chosen make the known way on from it '
                               'to the goal longer by this, and the way through it longer by '
                               'this than the best known way from the robot [m]', 0.05, 1000.0),
    'replan_horizon': Setting(HORIZON, 'exploring, a new local field is solved once this '
                              'fraction of the sensor range has been driven along a segment '
                              'with more than as much left (a receding horizon); 0 drives '
                              'each segment to its q_p, as the paper does [fraction]', 0.0,
                              1.0),
    'replan_switch_margin_m': Setting(SWITCH_MARGIN_M, 'a plan that switches to another way '
                                      'is taken only where it is shorter by this (eq. 5): on '
                                      'that horizon (its q_p more than 90 degrees off the '
                                      'segment\'s) than going on through the segment\'s q_p, '
                                      'on reaching q_p (a detour more than 90 degrees off the '
                                      'segment just driven) than the best q_p ahead [m]',
                                      0.0, 10.0),
    'replan_back_margin_m': Setting(BACK_MARGIN_M, 'on the receding horizon, a switch back to '
                                    'a way it switched from before is taken only where it is '
                                    'shorter by this (eq. 5) [m]', 0.0, 10.0),
    'wall_margin_m': Setting(WALL_MARGIN_M, 'clearance kept from sensed walls beyond the robot '
                             'radius by every local field segment [m]', 0.0, 0.5),
    'hard_margin_m': Setting(HARD_MARGIN_M, 'clearance beyond the robot radius below which '
                             'no route is planned (the optimiser\'s hard_margin_m) [m]', 0.0,
                             0.5),
    'check_margin_m': Setting(CHECK_MARGIN_M, 'clearance beyond the robot radius an evolved '
                              'route must keep on the planner\'s map to be followed (at most '
                              'hard_margin_m) [m]', 0.0, 0.5),
    'mode': Setting('explore', "the optimiser's mode: 'explore' (routes may bet on unseen "
                    "space) or 'conservative' (sensed free space only)"),
    'explore_budget': Setting(EXPLORE_BUDGET, 'explore: a bet on unseen space is given up for '
                              'the known way once the distance driven plus the known way on '
                              'exceeds (1 + this) times the best proven length [fraction]',
                              0.0, 10.0),
    'max_bets': Setting(MAX_BETS, 'explore: routes through unseen space one attempt takes up '
                        'at most', 0, 100),
    'ga_population': Setting(_GA.population, 'individuals of the q_p genetic algorithms', 2,
                             10000),
    'ga_crossover': Setting(_GA.crossover, 'crossover probability of the q_p genetic '
                            'algorithms', 0.0, 1.0),
    'ga_mutation': Setting(_GA.mutation, 'per-bit mutation probability of the q_p genetic '
                           'algorithms', 0.0, 1.0),
    'ga_generations': Setting(_GA.generations, 'generations of the q_p genetic algorithms', 1,
                              10000),
    'seed': Setting(0, 'seed of the q_p genetic algorithms', 0, 2 ** 31 - 1),
    'progress_timeout_s': Setting(PROGRESS_TIMEOUT_S, 'simulated seconds without progress '
                                  'along a segment before it is STUCK and tries another '
                                  'frontier [s]', 0.5, 3600.0),
    'route_timeout_s': Setting(60.0, 'wall seconds to wait for the reset response and then '
                               'for the evolved route between attempts [s]', 0.1, 3600.0),
    'reset_service': Setting('simulator/reset', 'Trigger service that resets the world '
                             'between attempts'),
}


def navigator_config(value: dict) -> NavigatorConfig:
    """Return the navigator's configuration from the parameters read; refuse inconsistent ones."""
    try:
        mode = Mode.parse(value['mode'])
    except ValueError as error:
        raise ValueError(f'parameter mode: {error}') from None
    if value['check_margin_m'] > value['hard_margin_m']:
        raise ValueError(f"parameter check_margin_m ({value['check_margin_m']} m) exceeds "
                         f"hard_margin_m ({value['hard_margin_m']} m)")
    if value['first_attempt'] > value['attempts']:
        raise ValueError(f"parameter first_attempt ({value['first_attempt']}) exceeds "
                         f"attempts ({value['attempts']})")
    return NavigatorConfig(
        planner=PlannerConfig(wall_margin_m=value['wall_margin_m'], ga=GAConfig(
            population=value['ga_population'], crossover=value['ga_crossover'],
            mutation=value['ga_mutation'], generations=value['ga_generations'],
            seed=value['seed'])),
        controller=ControllerConfig(max_linear_mps=value['max_linear_speed_mps'],
                                    max_angular_radps=value['max_angular_speed_radps'],
                                    lookahead_m=value['lookahead_m']),
        attempts=value['attempts'], goal_tolerance_m=value['goal_tolerance_m'],
        progress_timeout_s=value['progress_timeout_s'], route_mode=mode,
        replan_dearer_m=value['replan_dearer_m'], replan_horizon=value['replan_horizon'],
        replan_switch_margin_m=value['replan_switch_margin_m'],
        replan_back_margin_m=value['replan_back_margin_m'],
        hard_margin_m=value['hard_margin_m'], check_margin_m=value['check_margin_m'],
        explore_budget=value['explore_budget'], max_bets=value['max_bets'])


def lockstep_mismatch(simulator_lockstep: bool, planner_lockstep: bool) -> str:
    """Return what a simulator's lockstep that differs from the planner's breaks ('' if same)."""
    if simulator_lockstep == planner_lockstep:
        return ''
    if simulator_lockstep:
        effect = ('this planner takes the scans best effort, so a lost one holds simulated '
                  'time for lockstep_timeout_s, and it answers them between attempts, so '
                  'time runs on while the world is reset and the route evolved: results '
                  "depend on the machine's load")
    else:
        effect = ('this planner holds its scans unanswered between attempts, which does not '
                  'stop a simulator that is not waiting: its time runs on')
    return (f'the simulator runs with lockstep {simulator_lockstep} but this planner with '
            f'lockstep {planner_lockstep}: {effect}; set the same lockstep on both')
