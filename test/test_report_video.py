"""`arm-ftc report BAG --video`: the run rendered by MuJoCo, and the report without it."""
from arm_ftc.analysis import video
from arm_ftc.cli import main
from conftest import CONFIG
import numpy as np
import pytest

FIGURES = ('tracking.png', 'theta_hat.png', 'filter.png', 'ote.png', 'torque.png', 'arm.png',
           'arm.gif')


def _renderer_problem():
    """Return why mujoco.Renderer cannot be made here ('' when it can)."""
    video.headless_default()  # as `report --video` does, before MuJoCo is imported
    import mujoco
    try:
        mujoco.Renderer(mujoco.MjModel.from_xml_string('<mujoco/>'), 8, 8).close()
    except Exception as error:  # no display, no EGL, ...: all mean no video here
        return f'{type(error).__name__}: {error}'.splitlines()[0]
    return ''


RENDER_PROBLEM = _renderer_problem()


@pytest.fixture
def quick_figures(monkeypatch):
    """
    Stand in for Run.figures, which draws before the video is tried: one file a figure.

    The tests of a video that cannot be made check what the report does around it; the figures
    themselves are drawn (seconds of matplotlib) by test_video_is_the_recorded_run and the
    report tests of test_analysis.py.
    """
    from arm_ftc.analysis.report import Run

    def figures(self, out, band, start, arm=True):
        out.mkdir(parents=True, exist_ok=True)
        for name in FIGURES:
            (out / name).write_bytes(b'figure')
        return {name: out / name for name in FIGURES}
    monkeypatch.setattr(Run, 'figures', figures)


@pytest.fixture(scope='module')
def bag(shared):
    """Record 0.2 s of Example 1 with its arm from the URDF, once per session for every worker."""
    def record(folder):
        path = folder / 'bag'
        assert main(['sim', '--params-file', str(CONFIG / 'example1_urdf_proposed.yaml'),
                     '--duration', '0.2', '--output', str(path)]) == 0
        return path
    return shared('report_video_bag', record)


def test_headless_default_is_egl_only_without_display_and_choice():
    for environ, expected in (({}, 'egl'), ({'DISPLAY': ':0'}, None),
                              ({'MUJOCO_GL': 'glfw'}, 'glfw')):
        video.headless_default(environ)
        assert environ.get('MUJOCO_GL') == expected


def test_frames_follow_the_run_at_25_per_second_and_are_capped():
    assert len(video.frame_rows(np.linspace(0.0, 0.2, 201))) == 6
    assert len(video.frame_rows(np.linspace(0.0, 20.0, 20001))) == video.MAX_FRAMES
    assert list(video.frame_rows(np.array([0.0]))) == [0]


@pytest.mark.skipif(bool(RENDER_PROBLEM), reason=f'mujoco.Renderer: {RENDER_PROBLEM}')
def test_video_is_the_recorded_run(bag, tmp_path, capsys):
    from PIL import Image
    out = tmp_path / 'report'
    assert main(['report', str(bag), '--video', '--out', str(out)]) == 0
    assert 'video skipped' not in capsys.readouterr().err
    assert all((out / name).stat().st_size > 1000 for name in FIGURES)
    with Image.open(out / video.FILE_NAME) as gif:
        assert gif.size == (video.WIDTH, video.HEIGHT)
        assert gif.n_frames == 6  # 0.2 s at 25 frames a second, both ends
        assert gif.info['duration'] == 40  # ms: the run's own speed
        frames = []
        for k in (0, gif.n_frames - 1):
            gif.seek(k)
            frames.append(np.asarray(gif.convert('RGB'), dtype=int))
    from arm_ftc.analysis.report import load
    trajectory = load(bag).trajectory
    rows = video.frame_rows(trajectory.t)
    assert np.abs(trajectory['q'][rows[0]] - trajectory['q'][rows[-1]]).max() > 0.05
    changed = np.any(frames[0] != frames[1], axis=2)
    assert changed.mean() > 0.005  # the arm moved between them, so did its picture


def test_no_gl_context_writes_the_rest_and_says_so_in_one_line(bag, tmp_path, capsys,
                                                               monkeypatch, quick_figures):
    def no_context(*args, **kwargs):
        raise RuntimeError('cannot create an EGL context\nsecond line')

    import mujoco
    monkeypatch.setattr(mujoco, 'Renderer', no_context)
    out = tmp_path / 'report'
    assert main(['report', str(bag), '--video', '--out', str(out)]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [err[0]] and err[0].startswith('report: video skipped: no OpenGL context')
    assert 'cannot create an EGL context' in err[0]
    assert all((out / name).is_file() for name in FIGURES)
    assert not (out / video.FILE_NAME).exists()


def test_a_renderer_failing_later_is_skipped_too(bag, tmp_path, capsys, monkeypatch,
                                                 quick_figures):
    def broken(*args, **kwargs):
        raise ValueError('GL error 0x502')

    monkeypatch.setattr(video, 'render_video', broken)
    out = tmp_path / 'report'
    assert main(['report', str(bag), '--video', '--json', '--out', str(out)]) == 0
    captured = capsys.readouterr()
    assert captured.err.strip() == ('report: video skipped: MuJoCo rendering failed (GL error '
                                    '0x502)')
    assert '"video"' not in captured.out
    assert all((out / name).is_file() for name in FIGURES)


def test_a_model_without_a_mujoco_model_is_one_line():
    from types import SimpleNamespace
    run = SimpleNamespace(parameters={'model': 'three_link', 'plant.mujoco.mjcf': ''},
                          model=SimpleNamespace(joint_names=('a',)))
    with pytest.raises(video.VideoError, match="model 'three_link' has no MuJoCo model"):
        video.make_physics(run)
