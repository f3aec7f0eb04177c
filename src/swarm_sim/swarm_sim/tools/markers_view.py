"""Draw one frame of a recording's ``/swarm/markers`` in 3D, headless, to a PNG.

What Foxglove's (or RViz's) 3D panel shows of the markers, without either app: the
``visualization_msgs/MarkerArray`` of ``swarm_up --record``'s ``recording/`` bag (or any MCAP
file) is decoded
with its recorded schema and drawn with matplotlib, marker type by marker type (spheres,
cylinders, arrows, line strips and lists with their per-vertex colours, sphere lists, text).
The camera looks from the south-west and above, as the 3D panel's default does.

    ros2 run swarm_sim markers_view results/run/recording --time 12 --output m.png
"""

import argparse
from pathlib import Path
import sys

import numpy as np


SPHERE, CYLINDER, ARROW, LINE_STRIP, LINE_LIST, SPHERE_LIST, TEXT = 2, 3, 0, 4, 5, 7, 9


def mcap_file(path):
    """Return the MCAP file of ``path``: the file itself, or the one of a rosbag2 bag folder."""
    path = Path(path)
    if not path.is_dir():
        return path
    files = sorted(path.glob('*.mcap'))
    if len(files) != 1:
        raise FileNotFoundError(f'{path} is a folder with {len(files)} MCAP files, not a bag '
                                'of one (give the .mcap file itself)')
    return files[0]


def read_frames(path, topic='/swarm/markers'):
    """Return ``[(sim time [s], MarkerArray), ...]`` of ``topic`` in an MCAP file or a bag."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    path = mcap_file(path)
    frames = []
    with open(path, 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        for _, _, _, msg in reader.iter_decoded_messages(topics=[topic]):
            if msg.markers:
                stamp = msg.markers[0].header.stamp
                frames.append((stamp.sec + stamp.nanosec * 1e-9, msg))
    return frames


def _rgba(c):
    return (c.r, c.g, c.b, c.a)


def _xyz(points):
    return np.array([[p.x, p.y, p.z] for p in points]).reshape(-1, 3)


def draw(array, path, title='', elevation=35.0, azimuth=-120.0):
    """Draw one MarkerArray to the PNG ``path``."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    from mpl_toolkits.mplot3d.art3d import Line3DCollection

    fig = plt.figure(figsize=(8.0, 6.0), dpi=110)
    ax = fig.add_subplot(projection='3d', computed_zorder=False)
    ax.set_facecolor((0.13, 0.13, 0.15))
    fig.patch.set_facecolor((0.13, 0.13, 0.15))
    everything = []
    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, 24), np.linspace(0, np.pi, 12))
    for m in array.markers:
        p = np.array([m.pose.position.x, m.pose.position.y, m.pose.position.z])
        s = np.array([m.scale.x, m.scale.y, m.scale.z])
        color = _rgba(m.color)
        if m.type == SPHERE:
            ax.plot_surface(p[0] + s[0] / 2 * np.cos(u) * np.sin(v),
                            p[1] + s[1] / 2 * np.sin(u) * np.sin(v),
                            p[2] + s[2] / 2 * np.cos(v), color=color, shade=True, lw=0)
            everything.append(p)
        elif m.type == CYLINDER:
            a, h = np.meshgrid(np.linspace(0, 2 * np.pi, 32), np.array([-0.5, 0.5]) * s[2])
            ax.plot_surface(p[0] + s[0] / 2 * np.cos(a), p[1] + s[1] / 2 * np.sin(a), p[2] + h,
                            color=color, shade=True, lw=0)
            everything += [p - s / 2, p + s / 2]
        elif m.type == ARROW and len(m.points) == 2:
            tail, head = _xyz(m.points)
            ax.quiver(*tail, *(head - tail), color=color, lw=1.5, arrow_length_ratio=0.25)
        elif m.type in (LINE_STRIP, LINE_LIST) and len(m.points) > 1:
            xyz = _xyz(m.points)
            if m.type == LINE_STRIP:
                segments = np.stack([xyz[:-1], xyz[1:]], axis=1)
            else:
                segments = xyz.reshape(-1, 2, 3)
            colors = [color] * len(segments)
            if m.colors:
                vertex = np.array([_rgba(c) for c in m.colors])
                colors = vertex[1:] if m.type == LINE_STRIP else vertex[1::2]
            ax.add_collection3d(Line3DCollection(segments, colors=colors,
                                                 linewidths=max(1.0, 60 * s[0])))
            everything.append(xyz)
        elif m.type == SPHERE_LIST and m.points:
            xyz = _xyz(m.points)
            ax.scatter(*xyz.T, s=40, color=color, depthshade=False)
        elif m.type == TEXT:
            ax.text(*p, m.text, color=color, fontsize=8, ha='center')
    points = np.vstack([np.reshape(e, (-1, 3)) for e in everything])
    low, high = points.min(axis=0), points.max(axis=0)
    middle, half = (low + high) / 2, max(high[:2] - low[:2]) / 2 + 0.3
    ax.set_xlim(middle[0] - half, middle[0] + half)
    ax.set_ylim(middle[1] - half, middle[1] + half)
    ax.set_zlim(0.0, max(high[2] + 0.3, 1.5))
    ax.set_box_aspect((1, 1, max(high[2] + 0.3, 1.5) / (2 * half)))
    ax.view_init(elev=elevation, azim=azimuth)
    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        axis.set_pane_color((0.2, 0.2, 0.23, 1.0))
        axis.label.set_color('0.8')
        axis.set_tick_params(colors='0.7', labelsize=7)
    ax.set_xlabel('x [m]')
    ax.set_ylabel('y [m]')
    ax.set_zlabel('z [m]')
    ax.set_title(title, color='0.9', fontsize=10)
    fig.tight_layout()
    fig.savefig(path, format='png', facecolor=fig.get_facecolor())
    plt.close(fig)


def build_parser():
    """Return the command-line parser of the markers view."""
    parser = argparse.ArgumentParser(
        prog='ros2 run swarm_sim markers_view',
        description='Draw one frame of the /swarm/markers of a recording (swarm_up --record) '
                    'in 3D to a PNG, as the 3D panel of Foxglove or RViz shows them.',
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument('recording',
                        help='the recording/ bag of swarm_up --record, or an MCAP file')
    parser.add_argument('--time', type=float, default=None,
                        help='sim time of the frame [s]; default the last frame')
    parser.add_argument('--output', default='markers.png', help='PNG to write')
    parser.add_argument('--title', default=None, help='title; default the frame time')
    return parser


def main(argv=None):
    """Entry point; returns the exit status."""
    args = build_parser().parse_args(argv)
    try:
        frames = read_frames(args.recording)
    except Exception as error:  # noqa: BLE001 - the MCAP reader raises many types
        print(f'error: cannot read {args.recording}: {error}', file=sys.stderr)
        return 2
    if not frames:
        print(f'error: {args.recording} has no /swarm/markers: record with swarm_up --record',
              file=sys.stderr)
        return 2
    times = np.array([t for t, _ in frames])
    k = len(frames) - 1 if args.time is None else int(np.argmin(np.abs(times - args.time)))
    title = args.title if args.title is not None else f'/swarm/markers at t = {times[k]:.1f} s'
    draw(frames[k][1], Path(args.output), title=title)
    print(args.output)
    return 0


if __name__ == '__main__':
    sys.exit(main())
