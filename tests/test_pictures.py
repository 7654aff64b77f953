"""Pictures: every environment's ``render_mode="rgb_array"``, videos through Gymnasium's RecordVideo, PNG files."""

import gymnasium
import numpy as np
import pytest
from gymnasium.wrappers import RecordVideo
from PIL import Image

import domains  # noqa: F401  (registers fmdp/DeicticGame-v0)
import fmdp
from fmdp.env.environment import GENERIC_ID
from fmdp.render.png import write_png


@pytest.mark.parametrize("domain", ["coffee_robot", "tests/data/tiny_rddl.spudd", "rddl:SysAdmin_MDP_ippc2011/1"])
def test_every_domain_draws_its_state(domain):
    env = gymnasium.make(GENERIC_ID, domain=domain, render_mode="rgb_array")
    env.reset(seed=0)
    first = env.render()
    assert first.ndim == 3 and first.shape[2] == 3 and first.dtype == np.uint8 and first.shape[0] > 40
    pictures = [first]
    for _ in range(8):
        env.step(env.action_space.sample())
        pictures.append(env.render())
    assert any(p.shape != first.shape or (p != first).any() for p in pictures[1:])  # the picture follows the state


@pytest.mark.parametrize("env_id, kwargs", [(GENERIC_ID, {"domain": "coffee_robot"}), ("fmdp/DeicticGame-v0", {})])
def test_record_video_writes_an_episode_to_a_file(tmp_path, env_id, kwargs):
    env = RecordVideo(
        gymnasium.make(env_id, render_mode="rgb_array", max_episode_steps=12, **kwargs),
        video_folder=str(tmp_path / "videos"),
        episode_trigger=lambda episode: True,
        disable_logger=True,
    )
    env.reset(seed=0)
    done = False
    while not done:
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        done = terminated or truncated
    env.close()
    videos = sorted((tmp_path / "videos").glob("*.mp4"))
    assert len(videos) == 1 and videos[0].stat().st_size > 1000 and b"ftyp" in videos[0].read_bytes()[:64]


def test_png_files_hold_the_image(tmp_path):
    image = np.random.default_rng(0).integers(0, 256, size=(17, 23, 3), dtype=np.uint8)
    path = write_png(tmp_path / "x.png", image)
    np.testing.assert_array_equal(np.asarray(Image.open(path).convert("RGB")), image)
    with pytest.raises(ValueError, match="expected an \\(H, W, 3\\) uint8 image"):
        write_png(tmp_path / "y.png", image[..., 0])


GRID = """
[[variables]]
foreach = "who"
name = "x{who}"
states = ["0", "1", "2", "3"]

[[variables]]
foreach = "who"
name = "y{who}"
states = ["0", "1", "2"]

[index]
who = { from = 1, to = 2 }

[[actions]]
name = "stay"

[[cpds]]
foreach = "who"
child = "x{who}"
parents = ["x{who}"]
mechanism = "copy"

[[cpds]]
foreach = "who"
child = "y{who}"
parents = ["y{who}"]
mechanism = "copy"

[[picture]]
foreach = "who"
x = "x{who}"
y = "y{who}"
label = "{who}"
"""


def test_declared_coordinates_are_drawn_on_a_grid(tmp_path):
    from fmdp.render.state_picture import CELL, MARGIN, MARKER_COLORS, grid_size

    (tmp_path / "grid.toml").write_text(GRID)
    env = gymnasium.make(GENERIC_ID, domain=str(tmp_path / "grid.toml"), render_mode="rgb_array").unwrapped
    env.reset(seed=0)
    assert grid_size(env.mdp) == (4, 3)
    for first, second in (((0, 0), (3, 2)), ((2, 1), (1, 2))):
        env.state = np.array([first[0], second[0], first[1], second[1]])  # x1, x2, y1, y2 in declaration order
        image = env.render()
        top = image.shape[0] - (MARGIN * 2 + 3 * CELL) + MARGIN
        for k, (x, y) in enumerate((first, second)):
            pixel = image[top + y * CELL + 4, MARGIN + x * CELL + 4]  # inside the cell, off the label
            assert tuple(pixel) == MARKER_COLORS[k], (k, x, y, tuple(pixel))
    (tmp_path / "bad.toml").write_text(GRID.replace('x = "x{who}"', 'x = "z{who}"'))
    with pytest.raises(fmdp.DomainError, match=r"bad.toml: picture\[0\]\{who=1\}.x: expected a variable of this domain, found 'z1'"):
        fmdp.load(tmp_path / "bad.toml")
