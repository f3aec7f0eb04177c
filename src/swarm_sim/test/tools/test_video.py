"""The animated top-down view of a flight (``swarm_up --video``)."""

import numpy as np
from PIL import Image
import pytest

from swarm_sim.core.arrays import WorldArrays
from swarm_sim.tools.video import frame_steps, write_video


def _world():
    return WorldArrays(goal=np.array([2.0, 0.0, 1.0]), goal_tolerance=0.5, altitude=1.0,
                       obstacle_centres=np.array([[1.0, 1.0, 1.0]]),
                       obstacle_radii=np.array([0.3]), obstacle_heights=np.array([2.0]),
                       obstacle_shapes=np.array([1], np.uint8), arena_min=np.zeros(3),
                       arena_max=np.full(3, 4.0))


def test_one_frame_per_tick_and_the_last_state():
    t = np.arange(81) / 40   # 2 s at 40 Hz
    np.testing.assert_array_equal(frame_steps(t, 0.2), np.arange(0, 81, 8))
    np.testing.assert_array_equal(frame_steps(t[:-3], 0.2), [*range(0, 78, 8), 77])


def _red_pixels(image):
    rgb = np.asarray(image.convert('RGB')).astype(int)
    return int(((rgb[..., 0] > 200) & (rgb[..., 1] < 60) & (rgb[..., 2] < 60)).sum())


def test_gif_shows_the_flight_and_flags_contacts(tmp_path):
    t = np.arange(81) / 40
    position = np.zeros((81, 2, 3))
    position[:, 0, 0] = t            # drone 0 flies along x
    position[:, 1, 1] = -t           # drone 1 along -y
    position[:3] = np.nan            # states never received are skipped
    path = write_video(tmp_path / 'flight.gif', t, position, _world(),
                       marks={'contacts': [(1.0, [0])]}, title='test')
    with Image.open(path) as gif:
        assert gif.n_frames == 10    # ticks 0.2 .. 2.0 s (0.0 had no state)
        red = []
        for k in range(gif.n_frames):
            gif.seek(k)
            red.append(_red_pixels(gif))
    assert red[0] == 0 and red[4] > 20 and red[-1] == 0   # the cross shows for a second
    assert not list(tmp_path.glob('.*'))   # no temporary file left


def test_unsupported_format_is_refused(tmp_path):
    with pytest.raises(ValueError, match='.gif or an .mp4'):
        write_video(tmp_path / 'flight.avi', np.zeros(1), np.zeros((1, 1, 3)), _world())
