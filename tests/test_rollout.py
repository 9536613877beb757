"""The viewer-free rollout command: summary, trace file, video, clear errors."""

import subprocess
import sys

import numpy as np
import pytest

from neural_homeostat import rollout


@pytest.mark.parametrize("task, kinds, intero", [("trp", 2, 2), ("thermal", 1, 2)])
def test_rollout_writes_a_trace_numpy_opens(tmp_path, capsys, task, kinds, intero):
    out = tmp_path / "trace.npz"
    rollout.main([f"task={task}", "steps=30", f"out={out}", "progress=false"])
    trace = np.load(out)
    assert trace["interoception"].shape == (30, intero)
    assert trace["torso_xy"].shape == (30, 2)
    assert trace["eaten"].shape == (30, kinds)
    assert trace["action"].shape == (30, 9 if task == "thermal" else 8)
    assert np.all(np.abs(trace["action"]) <= 1)
    line = capsys.readouterr().out.splitlines()[0]
    assert line.startswith(f"{task} policy=random seed=0: survived 30 steps (alive)")
    if task == "thermal":
        assert trace["temperature_celsius"].shape == (30,)
        assert "core temperature" in line


def test_rollout_stops_at_death_and_says_why(tmp_path, capsys):
    # Two decays of 0.6 take any start level (|x| <= 1/6) below -1: death on step 2.
    rollout.main(["steps=50", "options.nutrient_decay=0.6", "progress=false",
                  f"out={tmp_path / 't.npz'}"])
    trace = np.load(tmp_path / "t.npz")
    assert len(trace["reward"]) == 2
    assert str(trace["termination"]) == "viability"
    assert "survived 2 steps (ended by viability)" in capsys.readouterr().out


def test_zero_policy_rollout_is_reproducible(tmp_path):
    a = rollout.rollout(rollout.RolloutConfig(policy="zero", steps=20, progress=False))
    b = rollout.rollout(rollout.RolloutConfig(policy="zero", steps=20, progress=False))
    np.testing.assert_array_equal(a["torso_xy"], b["torso_xy"])
    assert np.all(a["action"] == 0)


def test_rollout_writes_a_gif_and_says_what_its_frames_cost(tmp_path, capsys):
    video = tmp_path / "clip.gif"
    rollout.main(["steps=5", "video_every=2", f"video={video}", "width=64", "height=48",
                  f"out={tmp_path / 't.npz'}", "progress=false"])
    assert video.read_bytes()[:6] in (b"GIF89a", b"GIF87a")
    err = capsys.readouterr().err
    assert "video: 3 frames at 64x48 (one every 2 steps); the first took" in err


def test_the_video_cost_is_the_first_frames_time_times_the_frames():
    cfg = rollout.RolloutConfig(steps=4000, video_every=2)
    assert rollout.video_frames(cfg) == 2000
    assert "about 3.3 min" in rollout.video_cost_line(cfg, 0.1)


@pytest.mark.parametrize("args, message", [
    (["task=nope"], "unknown task 'nope'"),
    (["steps=abc"], "steps"),
    (["policy=clever"], "unknown policy 'clever'"),
    (["policy=checkpoint"], "needs checkpoint=PATH"),
    (["video=clip.avi"], "video must end in .mp4 or .gif"),
    (["frobnicate=1"], "frobnicate"),
    (["options.n_blue=-1"], "n_blue must be >= 0"),
    (["video_every=0"], "video_every must be >= 1"),
    (["width=0"], "width must be >= 1"),
])
def test_bad_rollout_arguments_end_in_one_line(tmp_path, args, message):
    proc = subprocess.run([sys.executable, "-m", "neural_homeostat.rollout", "steps=2",
                           f"out={tmp_path / 't.npz'}", "progress=false", *args],
                          capture_output=True, text=True, cwd=tmp_path)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and message in lines[0]
