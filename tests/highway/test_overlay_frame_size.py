"""The render adapts to the frame (issue 22.4): at highway-env's default 600 x 150 the
legend, the read-out and the scale bar keep off the road and the cars, and
``ego_motion={"render_overlay": ...}`` turns each part of the overlay off.

The annotations are what a frame with them has that the same scene without them
(``render_overlay`` without the three parts, same seed) has not; the road and the cars are
taken from highway-env's own drawing of the scene (``env.unwrapped.render()``).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import radar_ego_env  # noqa: F401
from radar_ego_env.highway import overlays

LANE_LINE = (255, 255, 255)  # highway-env's LaneGraphics colour of lane markings
OTHER_CAR = (100, 200, 255)  # highway-env's VehicleGraphics.BLUE


def _render(size: tuple[int, int], parts: object, env_id: str = "RadarEgo/highway-fast-v0"):
    config = {"screen_width": size[0], "screen_height": size[1], "vehicles_count": 20}
    env = gym.make(env_id, render_mode="rgb_array", config=config,
                   ego_motion={"render_overlay": parts})  # fmt: skip
    try:
        env.reset(seed=3)
        for _ in range(2):
            env.step(1)
        return np.asarray(env.render()).copy(), np.asarray(env.unwrapped.render()).copy()
    finally:
        env.close()


def _mask(frame: np.ndarray, colour: tuple[int, int, int]) -> np.ndarray:
    return np.all(frame[..., :3] == np.asarray(colour, np.uint8), axis=-1)


@pytest.mark.parametrize(
    ("env_id", "size"),
    [
        ("RadarEgo/highway-fast-v0", (600, 150)),  # highway-env's default frame
        ("RadarEgo/highway-fast-v0", (600, 250)),
        ("RadarEgo/highway-fast-v0", (960, 320)),  # the demo's frame
        ("RadarEgo/roundabout-v1", (600, 600)),  # no free band: the corners
    ],
)
def test_annotations_keep_off_the_road_and_the_cars(env_id: str, size: tuple[int, int]) -> None:
    full, scene = _render(size, True, env_id)
    bare, _ = _render(size, ["detections", "velocities"], env_id)
    annotations = np.any(full != bare, axis=-1)
    road_and_cars = (
        _mask(scene, LANE_LINE) | _mask(scene, OTHER_CAR) | _mask(scene, overlays.EGO_COLOUR)
    )
    assert road_and_cars.sum() > 200  # the scene has a road and cars to cover
    assert not np.any(annotations & road_and_cars), "an annotation covers the road or a car"
    if "highway" in env_id:  # straight lanes: nothing between the outermost markings' rows
        rows = np.flatnonzero(_mask(scene, LANE_LINE).any(axis=1))
        assert not annotations[rows.min() : rows.max() + 1].any()
    assert 0.02 < annotations.mean() < 0.25  # drawn, and small against the frame


def test_render_overlay_turns_parts_off() -> None:
    size = (600, 150)
    nothing, scene = _render(size, False)
    empty, _ = _render(size, [])
    everything, _ = _render(size, True)
    readout_only, _ = _render(size, ["readout"])
    np.testing.assert_array_equal(nothing, empty)
    assert np.any(everything != nothing)
    # without this wrapper's parts the frame is the radar wrapper's (fields of view and
    # detections by the simulator's label) over highway-env's scene
    assert np.any(nothing != scene)
    drawn = np.any(readout_only != nothing, axis=-1)
    assert 0 < drawn.mean() < np.any(everything != nothing, axis=-1).mean()


def test_bad_render_overlay_is_one_line_error() -> None:
    with pytest.raises(ValueError, match="render_overlay"):
        gym.make("RadarEgo/highway-fast-v0", ego_motion={"render_overlay": ["legend", "logo"]})
