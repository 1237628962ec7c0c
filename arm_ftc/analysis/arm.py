"""
The arm itself, drawn from a run: snapshots as a PNG and the whole run as a GIF.

The arm is its URDF's kinematic skeleton (`UrdfArm.skeleton`: a segment from each joint to the
next, and to the farthest frame of the last link), placed by Pinocchio's forward kinematics at
q(t); the reference pose xd(t) is drawn beside it as a grey ghost, so that the tracking error
shows where it happens. An arm whose points all stay in one plane (the two-link arm) is drawn in
that plane, any other in 3D. Figures use the Agg canvas, never pyplot.

The animation's frames are blitted: the axes are drawn once, and each frame redraws only the two
poses over them (one line each, its segments separated by NaN) and the title. That is a few ms
a frame where matplotlib's PillowWriter, which redraws the whole figure, took a tenth of a
second and more in 3D; Pillow then writes the frames, on one shared palette, as the GIF.
"""
from pathlib import Path

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
import numpy as np
from PIL import Image

SNAPSHOTS = 6          # panels of the snapshot figure
ANIMATION_FRAMES = 100  # at most; spread evenly over the run
ARM_STYLE = {'color': 'tab:blue', 'linewidth': 3.0, 'marker': 'o', 'markersize': 4,
             'solid_capstyle': 'round'}
GHOST_STYLE = {'color': '0.55', 'linewidth': 3.0, 'alpha': 0.45, 'marker': 'o', 'markersize': 3,
               'linestyle': '--'}


class ArmView:
    """
    How the arm of `model` is projected: the plane it moves in, or 3D, and the axis limits.

    The view is fixed from the skeletons of q and xd at `samples` times, so that every frame of
    a run shares it.
    """

    def __init__(self, model, q, xd, samples=60):
        self.model = model
        rows = np.unique(np.linspace(0, len(q) - 1, min(samples, len(q))).astype(int))
        points = np.concatenate([model.skeleton(x).reshape(-1, 3)
                                 for source in (q, xd) for x in source[rows]])
        low, high = points.min(axis=0), points.max(axis=0)
        extent = high - low
        flat = extent <= 1e-9 * max(extent.max(), 1e-12)
        self.axes = [i for i in range(3) if not flat[i]] if flat.sum() == 1 else [0, 1, 2]
        centre = (low + high) / 2.0
        half = 0.55 * max(extent.max(), 1e-3)
        self.limits = [(centre[i] - half, centre[i] + half) for i in range(3)]

    @property
    def planar(self):
        return len(self.axes) == 2

    def add_axes(self, figure, *position):
        if self.planar:
            ax = figure.add_subplot(*position)
            ax.set_aspect('equal')
        else:
            ax = figure.add_subplot(*position, projection='3d')
            ax.set_box_aspect((1, 1, 1))
            ax.set_zlim(*self.limits[2])
            ax.set_zlabel('z (m)')
        labels = 'xyz'
        ax.set_xlim(*self.limits[self.axes[0]])
        ax.set_ylim(*self.limits[self.axes[1]])
        ax.set_xlabel(f'{labels[self.axes[0]]} (m)')
        ax.set_ylabel(f'{labels[self.axes[1]]} (m)')
        return ax

    def draw(self, ax, q, **style):
        """Draw the skeleton at q as one line artist."""
        return ax.plot(*self._coordinates(q), **style)[0]

    def update(self, artist, q):
        coordinates = self._coordinates(q)
        artist.set_data(coordinates[0], coordinates[1])
        if not self.planar:
            artist.set_3d_properties(coordinates[2])

    def _coordinates(self, q):
        """Return the skeleton's segments as one polyline per axis, NaN between segments."""
        segments = self.model.skeleton(q)
        gaps = np.full((len(segments), 1, 3), np.nan)
        points = np.concatenate([segments, gaps], axis=1).reshape(-1, 3)
        return [points[:, i] for i in self.axes]


def _frame_rows(count, frames):
    return np.unique(np.linspace(0, count - 1, min(frames, count)).round().astype(int))


def _figure(width, height):
    figure = Figure(figsize=(width, height), dpi=100)
    FigureCanvasAgg(figure)
    return figure


def snapshot_figure(trajectory, model, path, *, name='', snapshots=SNAPSHOTS):
    """Draw the arm at `snapshots` evenly spaced times, each beside its reference pose."""
    q, xd, t = trajectory['q'], trajectory['xd'], trajectory.t
    view = ArmView(model, q, xd)
    rows = _frame_rows(len(t), snapshots)
    columns = min(3, len(rows))
    lines = int(np.ceil(len(rows) / columns))
    figure = _figure(3.4 * columns, 3.3 * lines + 0.4)
    for panel, k in enumerate(rows, 1):
        ax = view.add_axes(figure, lines, columns, panel)
        view.draw(ax, xd[k], **GHOST_STYLE)
        view.draw(ax, q[k], **ARM_STYLE)
        ax.set_title(f't = {t[k]:.2f} s, OTE {np.linalg.norm(q[k] - xd[k]):.3g} rad', fontsize=9)
    figure.suptitle(f"arm (blue) and reference pose (grey){' -- ' + name if name else ''}",
                    fontsize=10)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.tight_layout()
    figure.savefig(path)
    return path


def animation(trajectory, model, path, *, name='', frames=ANIMATION_FRAMES, dpi=72):
    """Write a GIF of the whole run: up to `frames` frames, played at the run's own speed."""
    q, xd, t = trajectory['q'], trajectory['xd'], trajectory.t
    view = ArmView(model, q, xd)
    rows = _frame_rows(len(t), frames)
    span = float(t[rows[-1]] - t[rows[0]])
    figure = Figure(figsize=(4.8, 4.6), dpi=dpi)
    canvas = FigureCanvasAgg(figure)
    ax = view.add_axes(figure, 1, 1, 1)
    ghost = view.draw(ax, xd[rows[0]], animated=True, **GHOST_STYLE)
    arm = view.draw(ax, q[rows[0]], animated=True, **ARM_STYLE)
    title = ax.set_title(' ', fontsize=9, animated=True)
    figure.tight_layout()
    canvas.draw()
    background = canvas.copy_from_bbox(figure.bbox)
    images, palette = [], None
    for k in rows:
        canvas.restore_region(background)
        view.update(ghost, xd[k])
        view.update(arm, q[k])
        title.set_text(f"{name + ': ' if name else ''}t = {t[k]:.2f} s, "
                       f'OTE {np.linalg.norm(q[k] - xd[k]):.3g} rad')
        for artist in (ghost, arm, title):
            figure.draw_artist(artist)
        image = Image.frombuffer('RGBA', canvas.get_width_height(), bytes(canvas.buffer_rgba()),
                                 'raw', 'RGBA', 0, 1).convert('RGB')
        if palette is None:  # the first frame has every colour of the figure
            palette = image.quantize(colors=64, method=Image.Quantize.MEDIANCUT)
        images.append(image.quantize(palette=palette, dither=Image.Dither.NONE))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    milliseconds = int(round(1000.0 * span / max(len(rows) - 1, 1))) if span > 0 else 100
    images[0].save(path, save_all=True, append_images=images[1:], duration=max(milliseconds, 20),
                   loop=0)
    return path


def arm_figures(trajectory, model, out, *, name=''):
    """{'arm': snapshots PNG, 'arm_animation': GIF} in `out`, for a model with a skeleton."""
    out = Path(out)
    return {'arm': snapshot_figure(trajectory, model, out / 'arm.png', name=name),
            'arm_animation': animation(trajectory, model, out / 'arm.gif', name=name)}
