"""Concrete domains: declaration files plus the few mechanisms they need.

Each folder holds a ``domain.toml``; :func:`register` (the ``fmdp.plugins`` entry point) makes
them available to :func:`fmdp.make` by folder name.
"""

import tomllib
from pathlib import Path

import fmdp
from fmdp.env.registration import install

from .deictic_game import ENV_ID as GAME_ENV_ID

HERE = Path(__file__).parent

DOMAINS = {
    "sysadmin": "SysAdmin: a unidirectional ring of n computers (Guestrin et al. 2003)",
    "coffee_robot": "The coffee robot (Boutilier, Dearden & Goldszmidt), as in SPUDD's coffee example",
    "pursuit": "Look-alike objects on a corridor, a chaser and a follower among them (a deictic schema)",
    "deictic_game": "The deictic game of Korupolu & Ravindran / Ravindran, Barto & Mathew (world and schema)",
}


RENDERERS = {"deictic_game": "domains.deictic_game.env:render_png"}
BENCHMARKS = {
    "game": ("domains.deictic_game.bench:game", "deictic game world steps per second: generated, table-driven, batched numpy, pgmpy"),
    "agents": (
        "domains.deictic_game.bench:agents",
        "the DOS/IF agent loop per second with the weights of eq. 3 (projected, ratio, instructed)",
    ),
}
EXPERIMENTS = {
    "figure2": (
        "domains.deictic_game.figure2:main",
        "Figure 2 of the paper: DOS vs IF and IFgreedy in the deictic game, with its four claims",
        "domains.deictic_game.figure2:plan",
    ),
    "instructions": (
        "domains.deictic_game.instruction_kinds:main",
        "the instruction kinds of paper §4 (index, salient feature, period) and the estimates of §7: IF in the deictic game",
        "domains.deictic_game.instruction_kinds:plan",
    ),
}


def register() -> None:
    """Register every domain, renderer and benchmark of this package with fmdp's registry."""
    for name, description in DOMAINS.items():
        fmdp.register(name, HERE / name / "domain.toml", description)
    for name, target in RENDERERS.items():
        fmdp.register_renderer(name, target)
    for name, (target, description) in BENCHMARKS.items():
        fmdp.register_benchmark(name, target, description)
    for name, (target, description, plan) in EXPERIMENTS.items():
        fmdp.register_experiment(name, target, description, plan)
    step_limit = tomllib.loads((HERE / "deictic_game" / "domain.toml").read_text(encoding="utf-8"))["parameters"]["STEP_LIMIT"]
    fmdp.register_environment(
        GAME_ENV_ID,
        "domains.deictic_game.env:DeicticGameEnv",
        max_episode_steps=step_limit,
        vector_entry_point="domains.deictic_game.env:DeicticGameVectorEnv",
    )


install()  # the Gymnasium ids, once Gymnasium is imported (fmdp.env.registration)
