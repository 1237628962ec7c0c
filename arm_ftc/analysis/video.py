"""
The run rendered by MuJoCo: `arm-ftc report BAG --video` writes BAG/report/mujoco.gif.

The run's MuJoCo model is built as the plant builds it (`parameters.make_run_physics`: the run's
URDF or MJCF, or a closed form's shipped URDF), its qpos set from the recorded q at each frame
(mj_kinematics), and each frame rendered offscreen by `mujoco.Renderer` from one fixed free
camera that frames every pose of the run. A URDF's visual elements are dropped when it is built
for MuJoCo, so the arm is drawn as its body tree: a capsule from each body's origin to its
child's, a sphere at each joint; the reference pose xd is a translucent grey ghost beside it.
An MJCF's own geoms are rendered as well.

The format is a GIF written by Pillow (installed with matplotlib): an MP4 needs an encoder
(ffmpeg, imageio) the package does not otherwise depend on. Frames are spread evenly over the
run at about FPS frames per second of run time, at most MAX_FRAMES, and played at the run's own
speed.

Rendering needs an OpenGL context. On a machine without a display and without MUJOCO_GL set,
MUJOCO_GL=egl is set before MuJoCo is imported, as MuJoCo's documentation suggests for headless
machines (`headless_default`). Where no context can be made, `render_video` raises VideoError
with the one line the report prints; the rest of the report is written regardless.
"""
import os
from pathlib import Path

import numpy as np

WIDTH, HEIGHT = 480, 360
FPS = 25
MAX_FRAMES = 250
FILE_NAME = 'mujoco.gif'
ARM_RGBA = (0.12, 0.47, 0.71, 1.0)
JOINT_RGBA = (0.85, 0.33, 0.1, 1.0)
GHOST_RGBA = (0.85, 0.85, 0.85, 0.4)


class VideoError(RuntimeError):
    """The video cannot be made here; str() is the one line that says why."""


def headless_default(environ=os.environ):
    """Set MUJOCO_GL=egl when it is unset and there is no display; MuJoCo reads it at import."""
    if not environ.get('MUJOCO_GL') and not environ.get('DISPLAY') and \
            not environ.get('WAYLAND_DISPLAY'):
        environ['MUJOCO_GL'] = 'egl'


def frame_rows(t, fps=FPS, most=MAX_FRAMES):
    """Return the rows of the run's times `t` to render: ~fps per second of run, at most `most`."""
    span = float(t[-1] - t[0]) if len(t) else 0.0
    count = int(min(most, max(2, round(span * fps) + 1), len(t)))
    return np.unique(np.linspace(0, len(t) - 1, count).round().astype(int))


def _first_line(error):
    lines = str(error).strip().splitlines()
    return ' '.join(lines[0].split()) if lines else type(error).__name__


def make_physics(run):
    """Compile the run's MuJoCo model as its plant would; VideoError when the arm has none."""
    from arm_ftc.parameters import ConfigError, make_run_physics
    try:
        return make_run_physics(run.parameters, run.model)
    except (ConfigError, KeyError) as error:
        raise VideoError(f"model {run.parameters.get('model', '?')!r} has no MuJoCo model "
                         f'({_first_line(error)})') from None


def make_renderer(physics, width=WIDTH, height=HEIGHT):
    """Return a mujoco.Renderer; VideoError when no OpenGL context can be made here."""
    import mujoco
    try:
        return mujoco.Renderer(physics, height=height, width=width)
    except Exception as error:  # no display, no EGL device, MUJOCO_GL not usable: many kinds
        raise VideoError(f"no OpenGL context (MUJOCO_GL={os.environ.get('MUJOCO_GL', '')!r}: "
                         f'{_first_line(error)})') from None


class _Poser:
    """Body positions of `physics` at a joint vector, through mj_kinematics."""

    def __init__(self, physics, joint_names):
        import mujoco
        self.mujoco = mujoco
        self.physics = physics
        self.data = mujoco.MjData(physics)
        self.qpos = np.array([physics.jnt_qposadr[mujoco.mj_name2id(
            physics, mujoco.mjtObj.mjOBJ_JOINT, name)] for name in joint_names], dtype=int)

    def pose(self, q):
        self.data.qpos[self.qpos] = q
        self.mujoco.mj_kinematics(self.physics, self.data)
        return self.data.xpos.copy()


def _camera(physics, points):
    """Return a free camera at the centre of `points`, far enough back to see them all."""
    import mujoco
    camera = mujoco.MjvCamera()
    camera.type = mujoco.mjtCamera.mjCAMERA_FREE
    low, high = points.min(axis=0), points.max(axis=0)
    extent = float(np.max(high - low))
    if extent <= 1e-9:
        extent = max(float(physics.stat.extent), 0.1)
    camera.lookat[:] = (low + high) / 2.0
    camera.distance = 1.6 * extent
    camera.azimuth, camera.elevation = 135.0, -50.0
    return camera


def _add_tree(scene, physics, xpos, radius, rgba):
    """Append the body tree at body positions `xpos` to `scene`: capsules and joint spheres."""
    import mujoco
    identity = np.eye(3).ravel()
    for body in range(1, physics.nbody):
        parent = int(physics.body_parentid[body])
        start, end = xpos[parent], xpos[body]
        for kind, size, a, b in (
                (mujoco.mjtGeom.mjGEOM_CAPSULE, radius, start, end),
                (mujoco.mjtGeom.mjGEOM_SPHERE, 1.6 * radius, end, None)):
            if scene.ngeom >= scene.maxgeom:
                return
            if b is not None and np.linalg.norm(b - a) <= 1e-9:
                continue
            if b is None and not physics.body_jntnum[body]:
                continue
            geom = scene.geoms[scene.ngeom]
            colour = rgba if b is not None or rgba[3] < 1.0 else JOINT_RGBA
            mujoco.mjv_initGeom(geom, kind, np.array([size, 0.0, 0.0]), a, identity,
                                np.asarray(colour, dtype=np.float32))
            if b is not None:
                mujoco.mjv_connector(geom, kind, radius, a, b)
            scene.ngeom += 1


def render_video(run, path, *, width=WIDTH, height=HEIGHT, fps=FPS, most=MAX_FRAMES):
    """
    Render the run `run` (a report.Run) with MuJoCo into the GIF `path`; return its path.

    VideoError when the arm has no MuJoCo model or no OpenGL context can be made.
    """
    from PIL import Image
    trajectory = run.trajectory
    t, q, xd = trajectory.t, trajectory['q'], trajectory['xd']
    physics = make_physics(run)
    rows = frame_rows(t, fps, most)
    poser = _Poser(physics, run.model.joint_names)
    arm = [poser.pose(q[k]) for k in rows]
    ghost = [poser.pose(xd[k]) for k in rows]
    points = np.concatenate(arm + ghost)
    camera = _camera(physics, points)
    radius = 0.02 * max(float(np.ptp(points, axis=0).max()), 0.1)
    renderer = make_renderer(physics, width, height)
    images = []
    try:
        for k, (at, reference) in enumerate(zip(arm, ghost)):
            poser.pose(q[rows[k]])
            renderer.update_scene(poser.data, camera)
            _add_tree(renderer.scene, physics, reference, 0.8 * radius, GHOST_RGBA)
            _add_tree(renderer.scene, physics, at, radius, ARM_RGBA)
            images.append(Image.fromarray(renderer.render()))
    except Exception as error:  # a context made but unusable: a GL error at the first frame
        raise VideoError(f'MuJoCo cannot render here ({_first_line(error)})') from None
    finally:
        renderer.close()
    span = float(t[rows[-1]] - t[rows[0]])
    duration = max(20, int(round(1000.0 * span / max(len(rows) - 1, 1))))  # ms, GIF's unit
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    palette = images[0].quantize(colors=128, method=Image.Quantize.MEDIANCUT)
    frames = [image.quantize(palette=palette, dither=Image.Dither.NONE) for image in images]
    frames[0].save(path, save_all=True, append_images=frames[1:], duration=duration, loop=0)
    return path
