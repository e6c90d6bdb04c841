"""The animation of an attempt: one frame per period, things drawn where they stand then."""

import math

import numpy as np
import pytest
from PIL import Image

from ehpf_ros.evaluation.animation import (animate_attempt, FRAME_PERIOD_S, frame_times,
                                           MAX_FRAMES, pose_at)
from ehpf_ros.evaluation.experiment import parse_arguments
from ehpf_ros.evaluation.worldgen import world_to_dict
from ehpf_ros.world.model import load_world, parse_world


def test_frames_are_a_period_apart_and_long_attempts_keep_to_the_cap():
    assert np.allclose(frame_times(2.0, 4.0), [2.0, 2.5, 3.0, 3.5, 4.0])
    assert len(frame_times(0.0, 0.0)) == 1
    long = frame_times(0.0, 10 * MAX_FRAMES * FRAME_PERIOD_S)
    assert len(long) == MAX_FRAMES and long[-1] == pytest.approx(10 * MAX_FRAMES * FRAME_PERIOD_S)


def test_the_pose_of_a_frame_is_the_last_one_before_it():
    odom = np.array([[0.0, 1.0, 1.0, 0.0], [1.0, 2.0, 1.0, 0.5], [2.0, 3.0, 1.0, 1.0]])
    assert pose_at(odom, 1.5).tolist() == [2.0, 1.0, 0.5]
    assert pose_at(odom, -1.0).tolist() == [1.0, 1.0, 0.0]


def test_a_gif_of_a_changing_world_has_a_frame_per_period_and_shows_the_disc_move(tmp_path):
    data = world_to_dict(load_world('two_walls'))
    data['moving'] = [{'radius': 0.6, 'speed': 1.0, 'waypoints': [[2.0, 8.0], [7.0, 8.0]]}]
    data['doors'] = [{'wall': [4.0, 0.0, 4.0, 2.5], 'period': 4.0, 'open': 2.0}]
    world = parse_world(data)
    t = np.arange(0.0, 4.01, 0.1)
    odom = np.column_stack([t, 8.75 - 0.2 * t, np.full_like(t, 7.0), np.full_like(t, math.pi)])
    gif = animate_attempt(world, odom, 0.0, 4.0, 1, tmp_path / 'a.gif', waits=[[8.0, 7.0]])
    image = Image.open(gif)
    assert image.n_frames == len(frame_times(0.0, 4.0)) == 9
    frames = []
    for k in (0, 4):  # t = 0 s, the disc at (2, 8); t = 2 s, 2 m on, the door open
        image.seek(k)
        frames.append(np.asarray(image.convert('RGB'), dtype=int))
    changed = np.abs(frames[0] - frames[1]).sum(axis=2) > 60
    assert changed.mean() > 0.01  # the disc, the robot, the trail, the door and the title
    with pytest.raises(ValueError, match='no pose'):
        animate_attempt(world, odom, 10.0, 12.0, 1, tmp_path / 'b.gif')


def test_the_experiment_animates_on_request_only():
    assert not parse_arguments(['--world', 'two_walls', '--out', 'x']).animate
    assert parse_arguments(['--world', 'two_walls', '--out', 'x', '--animate']).animate
