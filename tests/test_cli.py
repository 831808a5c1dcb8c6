import json
import os
import subprocess
import sys

import numpy as np
from typer.testing import CliRunner

from llmhrc.cli import app
from llmhrc.doctor import check_rendering

runner = CliRunner()


def test_run_sequence_prints_one_json_object_with_the_trial_counts():
    res = runner.invoke(app, ["sim", "run-sequence", "--task", "power_on_microwave", "--seeds", "2", "--json"])
    assert res.exit_code == 0, res.output
    report = json.loads(res.stdout.strip().splitlines()[-1])
    assert report["task"] == "power_on_microwave" and report["trials"] == 2
    assert 0 <= report["successes"] <= 2 and report["success_rate"] == report["successes"] / 2
    assert isinstance(report["failures"], list) and len(report["per_trial"]) == 2


def test_run_sequence_rejects_an_unknown_task_with_the_list_of_tasks():
    res = runner.invoke(app, ["sim", "run-sequence", "--task", "make_coffee", "--seeds", "1"])
    assert res.exit_code != 0 and "put_stack" in res.output


def test_render_writes_rgb_and_depth_side_by_side(tmp_path):
    import imageio.v3 as iio

    out = tmp_path / "scene.png"
    res = runner.invoke(app, ["sim", "render", "--seed", "3", "--out", str(out)])
    assert res.exit_code == 0, res.output
    img = iio.imread(out)
    assert img.shape == (480, 1280, 3)
    assert np.std(img[:, :640]) > 10 and np.std(img[:, 640:]) > 10  # both panels show something


def test_the_help_lists_the_commands_a_newcomer_needs():
    res = runner.invoke(app, ["--help"])
    for cmd in ("demo", "doctor", "sim", "plan", "plan-eval"):
        assert cmd in res.output


def test_doctor_reports_a_missing_rendering_backend_with_what_to_install(monkeypatch):
    monkeypatch.setenv("MUJOCO_GL", "osmesa-missing")
    c = check_rendering(timeout=60)
    assert c.status == "fail" and "MUJOCO_GL=osmesa-missing" in c.detail and "apt-get install" in c.detail


def test_a_renderer_that_cannot_start_raises_a_clear_error(monkeypatch):
    import mujoco

    from llmhrc.core import RenderingUnavailableError
    from llmhrc.robot.sim import kitchen
    from llmhrc.robot.sim.robot import SimHSR

    def broken(*a, **k):
        raise mujoco.FatalError("gladLoadGL error")

    monkeypatch.setattr(mujoco, "Renderer", broken)
    with SimHSR(kitchen.generate(0)) as robot:
        try:
            robot.camera_frame()
        except RenderingUnavailableError as e:
            assert "libegl1" in str(e) and "llmhrc doctor" in str(e)
        else:
            raise AssertionError("expected RenderingUnavailableError")


def test_the_llmhrc_entry_point_is_installed():
    exe = os.path.join(os.path.dirname(sys.executable), "llmhrc")
    res = subprocess.run([exe, "sim", "tasks"], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0 and "warm_up_apple" in res.stdout
