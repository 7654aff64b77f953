"""The deictic game's experiment settings: the generic agents (:mod:`inference.agents`) configured
with the game's own parameters — its step limit, role block, ν and identification threshold."""

from __future__ import annotations

from functools import cache
from typing import Any

import fmdp
from inference.agents import AgentConfig, AgentKernels

__all__ = ["SCHEMA", "agent_config", "game_kernels"]

SCHEMA = "fetch"


@cache
def _parameters() -> dict[str, Any]:
    return dict(fmdp.make("deictic_game").parameters)


def agent_config(**settings: Any) -> AgentConfig:
    """An :class:`AgentConfig` for the game: STEP_LIMIT, ROLE_BLOCK, NU and IDENTIFY_AT from the
    declaration (world parameters), then ``settings`` (which win)."""
    p = _parameters()
    game = {"step_limit": int(p["STEP_LIMIT"]), "role_block": int(p["ROLE_BLOCK"]), "nu": float(p["NU"]), "threshold": float(p["IDENTIFY_AT"])}
    return AgentConfig(**{**game, **settings})


def game_kernels(**world_parameters: Any) -> AgentKernels:
    """The game world as declared (delayer adversary 1, retriever adversary 2: the agents redraw the
    roles by relabelling), its schema and option MDP, compiled for the agents."""
    return AgentKernels(fmdp.make("deictic_game", **{**world_parameters, "DELAYER": 1, "RETRIEVER": 2}), SCHEMA)
