"""Off-screen GIF rendering: real (non-blank, moving) frames at the simulation rate, with overlays."""

from __future__ import annotations

from itertools import pairwise

import imageio.v2 as imageio
import numpy as np
import pytest
from conftest import EMPTY_ROAD

from highway_lc.experiments.env_factory import make_env
from highway_lc.experiments.rendering.gif import (
    ALERT_COLOUR,
    BANNER_HEIGHT,
    EGO_COLOUR,
    EXIT_COLOUR,
    NEIGHBOUR_COLOURS,
    EpisodeRecorder,
    record_episode,
    save_gif,
    short_action,
)
from highway_lc.policies.baselines import GapBaseline

QUICK = {"traffic_density": 10.0, "onramp_flow": 200.0, "fast_simulation": True}


def has_colour(frame: np.ndarray, colour, tolerance: int = 12) -> bool:
    return bool(np.any(np.all(np.abs(frame.astype(int) - np.array(colour)) <= tolerance, axis=-1)))


def colours_count(frame: np.ndarray) -> int:
    packed = frame[::2, ::2].astype(np.int32)
    return len(np.unique((packed[..., 0] << 16) | (packed[..., 1] << 8) | packed[..., 2]))


@pytest.fixture(scope="module")
def recorded():
    return record_episode(GapBaseline(10.0, QUICK), QUICK, seed=0, max_seconds=2.0, hold_seconds=0.0)


def test_frames_at_the_simulation_rate(recorded):
    frames, summary = recorded
    # 2 s at 10 Hz: the reset frame and 5 frames per 0.5 s decision.
    assert summary["steps"] == 4 and summary["fps"] == 10 and len(frames) == 21
    assert frames[0].shape == (200 + BANNER_HEIGHT, 900, 3) and frames[0].dtype == np.uint8


def test_frames_are_not_blank_and_move(recorded):
    frames, _ = recorded
    for frame in frames:
        assert frame.std() > 10 and colours_count(frame) > 5
    # The camera follows the ego: traffic and lane markings shift between consecutive frames.
    assert all(np.any(a != b) for a, b in pairwise(frames))


def test_hand_built_scene_shows_neighbours_labels_and_exit():
    """Ego with C0..C3 around it and the exit in view: every highlight is drawn."""
    config = {
        **EMPTY_ROAD,
        "offscreen_rendering": True,
        "distance_to_exit": 150.0,
        "onramp_position": 0.0,
        "onramp_length": 50.0,
        "scaling": 4.0,
    }
    env = make_env(config=config, render_mode="rgb_array")
    try:
        env.reset(seed=0)
        base = env.unwrapped
        base.clear_traffic()
        lane, target, speed = base.vehicle.origin_lane, base.vehicle.target_lane, base.vehicle.speed
        for lane_id, x in ((lane, 30.0), (target, 25.0), (lane, -25.0), (target, -30.0)):  # C0, C1, C2, C3
            base.add_vehicle(lane_id, x, speed)
        base.vehicle.observe_surroundings()
        recorder = EpisodeRecorder(env)
        plain = recorder.draw()
        recorder.proposed = 2  # as if the shield had replaced a proposed change by an abort
        base.action_type.last_action = 4
        shielded = recorder.draw()
    finally:
        env.close()
    for label, colour in NEIGHBOUR_COLOURS.items():
        assert has_colour(plain, colour), label
    assert has_colour(plain, EGO_COLOUR) and has_colour(plain, EXIT_COLOUR, tolerance=6)
    # The intervention is written in red in the banner.
    banner = slice(0, BANNER_HEIGHT)
    assert has_colour(shielded[banner], ALERT_COLOUR, tolerance=40)
    assert not has_colour(plain[banner], ALERT_COLOUR, tolerance=40)


def test_gif_round_trip(tmp_path, recorded):
    frames, summary = recorded
    path = tmp_path / "episode.gif"
    save_gif(frames, path, summary["fps"])
    decoded = [np.asarray(f)[..., :3] for f in imageio.mimread(path)]
    assert len(decoded) >= 10
    assert all(f.std() > 10 for f in decoded)
    assert any(np.any(a != b) for a, b in pairwise(decoded))


def test_short_action_names():
    assert short_action(3) == "3 change/follow C1"
    assert short_action(4) == "4 abort/follow C0"


def test_headless_render_prints_no_sdl_error_and_draws():
    """On a machine without a display, SDL must not probe X11/Wayland (it prints ``error:
    XDG_RUNTIME_DIR is invalid...``): a fresh process with none of SDL's or the desktop's variables."""
    import os
    import subprocess
    import sys

    script = (
        "from highway_lc.policies.baselines import GapBaseline\n"
        "from highway_lc.experiments.rendering.gif import record_episode\n"
        f"config = {QUICK!r}\n"
        "frames, _ = record_episode(GapBaseline(10.0, config), config, seed=0, max_seconds=0.5, hold_seconds=0.0)\n"
        "print(len(frames), float(frames[-1].mean()))\n"
    )
    scrubbed = ("SDL_VIDEODRIVER", "SDL_AUDIODRIVER", "DISPLAY", "WAYLAND_DISPLAY", "XDG_RUNTIME_DIR")
    env = {k: v for k, v in os.environ.items() if k not in scrubbed}
    result = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    assert "error" not in (result.stdout + result.stderr).lower(), result.stderr
    count, mean = result.stdout.split()
    assert int(count) > 1 and float(mean) > 10.0  # real frames, not the black ones of a disabled viewer
