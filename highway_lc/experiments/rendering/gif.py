"""Off-screen GIF of one episode, at the simulation rate, annotated with what the agent sees and does.

Frames come from highway-env's own viewer, drawn off-screen (``render_mode="rgb_array"``,
``offscreen_rendering=True``). highway-env 1.12 silently disables its viewer when
``SDL_VIDEODRIVER=dummy`` (every frame black); off-screen drawing needs no video driver, so we re-enable
the viewer in that case rather than ask users to unset the variable. On a machine without a display
(no ``DISPLAY`` / ``WAYLAND_DISPLAY``) and without a user choice of ``SDL_VIDEODRIVER``, SDL's own
``offscreen`` driver is selected before pygame's display starts: SDL would otherwise probe X11 and
Wayland and print ``error: XDG_RUNTIME_DIR is invalid or not set`` in a successful run.

Frames at the simulation rate (10 Hz, not only at the 2 Hz decisions): the env calls
``_automatic_rendering`` after every intermediate simulation sub-step, which hands over to the object
registered with ``set_record_video_wrapper`` (highway-env's hook for gymnasium's ``RecordVideo``); our
:class:`EpisodeRecorder` registers itself there and captures the last sub-step of each decision itself.

Each frame shows:

- the ego (green) and its observed neighbours C0..C3 in distinct colours, labelled (a crashed vehicle
  stays red, highway-env's colour);
- a marker line at the exit point (the ego must be in the exit lane there);
- a banner: time, the executed action (lateral + longitudinal), the ego's lane-change mode and lanes,
  speed and distance to the exit, and in red ``SHIELD: proposed X -> executed Y`` when the safety shield
  replaced the policy's action; the outcome (success / collision / time-out) at the end.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from highway_lc.envs.action import LATERAL_NAMES, split_action
from highway_lc.experiments.evaluation.statistics import EpisodeAccumulator

#: Colours (RGB) of the ego and of its neighbours C0..C3.
EGO_COLOUR = (50, 200, 0)
NEIGHBOUR_COLOURS = {
    "C0": (255, 140, 0),  # current-lane leader: orange
    "C1": (230, 0, 180),  # target-lane leader: magenta
    "C2": (240, 215, 0),  # current-lane follower: yellow
    "C3": (120, 70, 255),  # target-lane follower: violet
}
EXIT_COLOUR = (220, 30, 30)
BANNER_HEIGHT = 40
BANNER_BACKGROUND = (30, 30, 30)
TEXT_COLOUR = (235, 235, 235)
ALERT_COLOUR = (255, 70, 70)
SHORT_LONGITUDINAL = ("follow C0", "follow C1")
#: The manoeuvre counts of :class:`~highway_lc.experiments.evaluation.statistics.EpisodeResult` that ``render`` prints
#: with its summary.
RENDER_SUMMARY_STARTS = ("policy_changes", "shield_changes", "policy_aborts", "shield_aborts")
#: What ``render --find`` looks for in an episode: a test of its ``per_episode`` row (or ``render``'s summary).
FIND_EPISODES = {
    "policy-abort": lambda r: r["policy_aborts"] > 0,  # the policy's own abort command started a return
    "shield-abort": lambda r: r["shield_aborts"] > 0,
    "collision": lambda r: r["collision"],
}
#: Episodes searched per batch by :func:`find_episode` (one batched evaluation each).
FIND_CHUNK = 64


def short_action(action: int) -> str:
    """Compact action name for the banner, e.g. ``'3 change/follow C1'``."""
    lateral, longitudinal = split_action(action)
    return f"{action} {LATERAL_NAMES[lateral]}/{SHORT_LONGITUDINAL[longitudinal]}"


def use_offscreen_sdl_when_headless() -> None:
    """Select SDL's ``offscreen`` video driver if there is no display and the user chose no driver.

    Must run before pygame's display is initialised (SDL reads the variable then). Frames are drawn
    off-screen whichever driver runs; this only avoids SDL probing (and complaining about) X11/Wayland.
    """
    if "SDL_VIDEODRIVER" not in os.environ and not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY"):
        os.environ["SDL_VIDEODRIVER"] = "offscreen"


class EpisodeRecorder:
    """Captures annotated frames of an env at every simulation step.

    :param env: the (possibly wrapped) env, created with ``render_mode="rgb_array"``
    """

    def __init__(self, env) -> None:
        use_offscreen_sdl_when_headless()
        import pygame

        self.env = env
        self.base = env.unwrapped
        self.frames: list[np.ndarray] = []
        #: The policy's proposal for the decision being executed; the action type records what was
        #: executed (before the first sub-step), so the two differ exactly when the shield intervened.
        self.proposed: int | None = None
        self.outcome: str | None = None
        self.frames_per_sec = 0  # set by highway-env below
        self.base.set_record_video_wrapper(self)
        self._pygame = pygame
        self._font = None

    # --- highway-env's RecordVideo hook
    def _capture_frame(self) -> None:
        """Called by the env after each intermediate simulation sub-step."""
        self.capture()

    # --- drawing
    def capture(self) -> None:
        """Draw the current state and append it to :attr:`frames`."""
        self.frames.append(self.draw())

    def _viewer(self):
        if self.base.viewer is None:
            self.base.render()  # creates the off-screen viewer
            if os.environ.get("SDL_VIDEODRIVER") == "dummy":
                self.base.viewer.enabled = True  # see the module docstring
        return self.base.viewer

    def _fonts(self):
        if self._font is None:
            pygame = self._pygame
            pygame.font.init()
            self._font = (pygame.font.Font(None, 18), pygame.font.Font(None, 15))
        return self._font

    def _highlighted(self) -> dict:
        """{vehicle: (label, colour)} for the ego and its observed neighbours."""
        ego = self.base.vehicle
        marks = {}
        surroundings = ego.surroundings or ego.observe_surroundings()
        for label, vehicle in zip(NEIGHBOUR_COLOURS, surroundings.as_tuple(), strict=True):
            if vehicle is not None and vehicle not in marks:  # in the exit lane C1 is C0 and C3 is C2
                marks[vehicle] = (label, NEIGHBOUR_COLOURS[label])
        marks[ego] = ("ego", EGO_COLOUR)
        return marks

    def draw(self) -> np.ndarray:
        """The current frame, banner included, as an (H, W, 3) uint8 array."""
        pygame = self._pygame
        viewer = self._viewer()
        marks = self._highlighted()
        saved = {v: getattr(v, "color", None) for v in marks}
        for vehicle, (_, colour) in marks.items():
            if not vehicle.crashed:
                vehicle.color = colour  # highway-env's VehicleGraphics honours a ``color`` attribute
        try:
            self.base.enable_auto_render = True  # reset by the env at the end of each step
            viewer.display()
        finally:
            for vehicle, colour in saved.items():
                vehicle.color = colour
        surface = viewer.sim_surface
        big, small = self._fonts()
        self._draw_exit(surface, small)
        for vehicle, (label, _) in marks.items():
            if label != "ego" and surface.is_visible(vehicle.position):
                text = small.render(label, True, (0, 0, 0))
                surface.blit(text, text.get_rect(center=surface.vec2pix(vehicle.position)))
        width, height = surface.get_size()
        frame = pygame.Surface((width, height + BANNER_HEIGHT))
        frame.fill(BANNER_BACKGROUND)
        frame.blit(surface, (0, BANNER_HEIGHT))
        for row, (text, colour) in enumerate(self._banner_lines()):
            frame.blit(big.render(text, True, colour), (6, 4 + 18 * row))
        return np.ascontiguousarray(np.moveaxis(pygame.surfarray.array3d(frame), 0, 1))

    def _draw_exit(self, surface, font) -> None:
        g = self.base.geometry
        top = surface.pos2pix(g.x_exit, g.lane_center(0) - g.lane_width / 2)
        bottom = surface.pos2pix(g.x_exit, g.lane_center(g.ramp_lane) + g.lane_width / 2)
        if -10 < top[0] < surface.get_width() + 10:
            self._pygame.draw.line(surface, EXIT_COLOUR, top, bottom, 3)
            label = font.render("EXIT", True, EXIT_COLOUR)
            surface.blit(label, (top[0] - label.get_width() - 4, top[1] + 2))  # before the line: never clipped

    def _banner_lines(self) -> list[tuple[str, Any]]:
        base, ego = self.base, self.base.vehicle
        executed = base.action_type.last_action
        action = "-" if executed is None else short_action(executed)
        lanes = f"lane {ego.origin_lane}" + (f"->{ego.target_lane}" if ego.mode != "idle" else "")
        first = f"t={base.time:5.1f}s  action {action}  mode {ego.mode} ({lanes})"
        second = f"v={ego.speed:4.1f} m/s  exit in {base.geometry.x_exit - ego.position[0]:6.1f} m"
        colour = TEXT_COLOUR
        if self.proposed is not None and executed is not None and executed != self.proposed:
            second += f"   SHIELD: proposed {short_action(self.proposed)} -> executed {short_action(executed)}"
            colour = ALERT_COLOUR
        if self.outcome:
            second += f"   {self.outcome}"
            colour = ALERT_COLOUR if "COLLISION" in self.outcome else colour
        return [(first, TEXT_COLOUR), (second, colour)]


def outcome_text(info: dict, terminated: bool) -> str:
    """Banner text of how an episode ended."""
    if info.get("crashed"):
        return "COLLISION"
    if info.get("is_success"):
        return "SUCCESS: in the exit lane"
    return "MISSED THE EXIT" if terminated else "TIME LIMIT"


def record_episode(
    policy: Any,
    env_config: dict | None = None,
    seed: int = 0,
    shield: bool = False,
    max_seconds: float | None = None,
    hold_seconds: float = 1.0,
    backend: str = "highway-env",
) -> tuple[list[np.ndarray], dict]:
    """Run one episode of ``policy`` and capture its annotated frames at the simulation rate.

    :param policy: anything with SB3's ``predict`` (see :func:`highway_lc.policies.loading.resolve_policy`)
    :param env_config: config overrides of the scenario
    :param seed: reset seed
    :param shield: wrap the env in the safety shield
    :param max_seconds: stop after this much simulated time (default: the whole episode)
    :param hold_seconds: repeat the last frame this long, so the outcome can be read
    :param backend: simulation backend, ``highway-env``, ``sumo`` or ``batched`` (SUMO's or the batch's state drawn
        on a mirror road: :mod:`highway_lc.backends.sumo.env`, :mod:`highway_lc.backends.batched.mirror`)
    :return: the frames and a summary (``steps``, ``time``, ``success``, ``collision``, ``interventions``, ``fps``,
        and the changes and aborts started by the policy and by the shield, as in the evaluations' ``per_episode``)
    """
    from highway_lc.experiments.env_factory import make_env
    from highway_lc.experiments.evaluation.rollouts import act

    config = {**(env_config or {}), "offscreen_rendering": True}
    env: Any
    if backend == "batched":  # drawn on a highway-env road that mirrors the batch
        from highway_lc.backends.batched.mirror import BatchedMirror

        env = BatchedMirror(config, shield)
    else:
        env = make_env(backend, config, shield, render_mode="rgb_array")
    try:
        recorder = EpisodeRecorder(env)
        obs, info = env.reset(seed=seed)
        recorder.capture()
        base: Any = env.unwrapped  # the scenario env (time, config), not gymnasium's Env interface
        sums = EpisodeAccumulator(info, 1.0 / base.config["policy_frequency"])
        done = False
        while not done and (max_seconds is None or base.time < max_seconds - 1e-9):
            proposed = act(policy, obs, env)
            recorder.proposed = proposed
            obs, reward, terminated, truncated, info = env.step(proposed)
            sums.add(proposed, reward, info)
            done = terminated or truncated
            if done:
                recorder.outcome = outcome_text(info, terminated)
            recorder.capture()
        fps = int(base.config["simulation_frequency"])
        recorder.frames.extend([recorder.frames[-1]] * int(round(hold_seconds * fps)))
        episode = sums.result(seed, info, base.time)
        summary = {
            "steps": episode.decisions,
            "time": float(base.time),
            "frames": len(recorder.frames),
            "fps": fps,
            "success": episode.success,
            "collision": episode.collision,
            "interventions": episode.interventions,
            **{key: getattr(episode, key) for key in RENDER_SUMMARY_STARTS},
        }
        return recorder.frames, summary
    finally:
        env.close()


def save_gif(frames: list[np.ndarray], path: str | Path, fps: int) -> None:
    """Write frames as a looping GIF.

    :param frames: (H, W, 3) uint8 images
    :param path: output file
    :param fps: frames per second
    """
    import imageio.v2 as imageio

    if not frames:
        raise ValueError("no frames to write")
    imageio.mimsave(str(path), frames, duration=1000.0 / fps, loop=0)  # pillow plugin: duration in ms


def find_episode(
    policy: Any,
    kind: str,
    env_config: dict | None = None,
    seed: int = 0,
    shield: bool = False,
    limit: int = 1000,
    backend: str = "batched",
    accept=None,
):
    """The first seed of ``seed``, ``seed + 1``, ... (at most ``limit`` of them) whose episode is of ``kind``.

    The search runs whole episodes, :data:`FIND_CHUNK` seeds at a time, on ``backend`` (the batched one by
    default: many times faster than highway-env's, with the same episodes on every seed checked).

    :param policy: anything with SB3's ``predict`` (on a batch of observations for the batched backend)
    :param kind: a key of :data:`FIND_EPISODES`, e.g. ``policy-abort``: the policy itself started an abort
    :param limit: seeds searched at most
    :param accept: called with each candidate's seed; a candidate is taken when it returns True (e.g. the
        episode rendered on another backend is of ``kind`` too). Default: every candidate
    :return: the seed and its ``per_episode`` row (on the search's backend), or None when no seed matched
    :raises ValueError: an unknown ``kind``, ``limit`` < 1
    """
    from highway_lc.experiments.evaluation.rollouts import check_evaluation_size, evaluate_policy

    if kind not in FIND_EPISODES:
        raise ValueError(f"unknown episode kind {kind!r}: one of {', '.join(FIND_EPISODES)}")
    check_evaluation_size(limit, seed)
    wanted = FIND_EPISODES[kind]
    for start in range(seed, seed + limit, FIND_CHUNK):
        count = min(FIND_CHUNK, seed + limit - start)
        metrics = evaluate_policy(policy, env_config, count, start, shield, backend=backend)
        for row in metrics["per_episode"]:
            if wanted(row) and (accept is None or accept(row["seed"])):
                return row["seed"], row
    return None
