"""A GIF of HempHarvesterField-v2 under LQI: three passes and the two headland turns between them
on a 60 m x 100 m field (docs/img/field_episode.gif).

    python scripts/field_gif.py [OUTPUT] [--scenario nominal]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import gymnasium as gym
import numpy as np
from PIL import Image

import hemp_env  # noqa: F401 - registers the ids
from agents.control.lqr import LQI_WEIGHT, LQRPolicy

FIELD = [(0.0, 0.0), (60.0, 0.0), (60.0, 100.0), (0.0, 100.0)]
"""The field of the GIF (m): four passes of 46 m inside a 27 m headland."""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("output", nargs="?", default="docs/img/field_episode.gif")
    parser.add_argument("--scenario", default="field")
    parser.add_argument("--stride", type=int, default=20, help="control steps per frame")
    parser.add_argument("--size", type=int, default=320, help="frame size (pixels)")
    args = parser.parse_args()
    env = gym.make("hemp_env:HempHarvesterField-v2", field=FIELD, headland_width=27.0,
                   passes=3, start_pass=0, scenario=args.scenario, render_mode="rgb_array")
    policy = LQRPolicy(env.unwrapped.params, integral_weight=LQI_WEIGHT)
    obs, _ = env.reset(seed=1)
    state, start, frames, t, done = None, np.ones(1, bool), [], 0, False
    while not done:
        action, state = policy.predict(obs[None], state=state, episode_start=start)
        start = np.zeros(1, bool)
        obs, _, terminated, truncated, info = env.step(np.asarray(action, np.float32)[0])
        done = terminated or truncated
        if t % args.stride == 0 or done:
            frames.append(Image.fromarray(env.render()).resize((args.size, args.size),
                                                               Image.Resampling.LANCZOS))
        t += 1
    print(f"{t} steps, {info['termination']}, pass {info['pass_index']}, {len(frames)} frames")
    images = [f.quantize(colors=48, method=Image.Quantize.MEDIANCUT) for f in frames]
    output = Path(args.output)
    output.parent.mkdir(parents=True, exist_ok=True)
    images[0].save(output, save_all=True, append_images=images[1:], duration=80, loop=0,
                   optimize=True)
    print(output, f"{output.stat().st_size / 1024:.0f} KiB")


if __name__ == "__main__":
    main()
