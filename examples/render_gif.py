"""Render one episode of a trained model or a baseline to an annotated GIF (off-screen, 10 frames/s).

    python examples/render_gif.py --policy safe_ppo.zip --out episode.gif
    python examples/render_gif.py --policy gap --out gap.gif --max-seconds 10

Frames come from highway-env's viewer drawn off-screen (render_mode="rgb_array"); no display needed.
Do not set SDL_VIDEODRIVER=dummy yourself: highway-env 1.12 then draws black frames
(highway_lc.experiments.rendering.gif works around it when it is set).
"""

import argparse

import yaml

from highway_lc import quick
from highway_lc.experiments.rendering.gif import record_episode, save_gif
from highway_lc.policies.loading import resolve_policy

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--policy", default="gap", help="a model .zip, or a baseline: keep, change, gap, ttc")
parser.add_argument("--out", default="episode.gif")
parser.add_argument("--seed", type=int, default=20_000_000)
parser.add_argument("--env", default="{}", help='env config overrides as YAML, e.g. "{traffic_density: 10}"')
parser.add_argument("--shield", action="store_true", help="run with the safety shield")
parser.add_argument("--max-seconds", type=float, default=None, help="stop after this much simulated time")
args = parser.parse_args()
args.max_seconds = quick.cap("max_seconds", args.max_seconds)  # HIGHWAY_LC_QUICK=1 (the test suite): short
env_config = yaml.safe_load(args.env) or {}

# A baseline name or a model file -> anything with SB3's predict().
policy = resolve_policy(args.policy, env_config=env_config)

# Run the episode, capturing an annotated frame at every simulation step, and write the GIF.
frames, summary = record_episode(policy, env_config, seed=args.seed, shield=args.shield, max_seconds=args.max_seconds)
save_gif(frames, args.out, fps=summary["fps"])
print(
    f"wrote {args.out}: {summary['frames']} frames, {summary['time']:.1f} s simulated, success={summary['success']}, "
    f"collision={summary['collision']}"
)
