"""The deictic game's experiment settings: the generic agents (:mod:`inference.agents`) configured
with the game's own parameters — its step limit, role block, ν and identification threshold."""

from __future__ import annotations

import tomllib
from functools import cache, lru_cache
from pathlib import Path
from typing import Any

import fmdp
from fmdp.errors import did_you_mean
from inference.agents import AgentConfig, AgentKernels

__all__ = [
    "SCHEMA",
    "DECLARED_ROOM",
    "agent_config",
    "canonical_world",
    "declared_parameters",
    "game_kernels",
    "room_kernels",
    "room_parameters",
    "rooms",
]

SCHEMA = "fetch"
DECLARED_ROOM = "10x10"  # domain.toml's own room; the others are rooms.toml's


@cache
def rooms() -> dict[str, dict[str, Any]]:
    """The game's rooms by name: the declared one (no override) and those of ``rooms.toml``."""
    with open(Path(__file__).with_name("rooms.toml"), "rb") as f:
        return {DECLARED_ROOM: {}, **tomllib.load(f)}


def room_parameters(room: str, field: str = "room") -> dict[str, Any]:
    """The world parameters that make ``room`` (refused in one line, at ``field``, if there is no such room)."""
    if room not in rooms():
        raise fmdp.DomainError(field, f"one of {', '.join(rooms())}", repr(room), did_you_mean(room, rooms()))
    return dict(rooms()[room])


def room_kernels(room: str = DECLARED_ROOM) -> AgentKernels:
    """:func:`game_kernels` in ``room``."""
    return game_kernels(**room_parameters(room))


@cache
def declared_parameters() -> dict[str, Any]:
    """The game's parameters as declared."""
    return dict(fmdp.make("deictic_game").parameters)


def agent_config(**settings: Any) -> AgentConfig:
    """An :class:`AgentConfig` for the game: STEP_LIMIT, ROLE_BLOCK, NU and IDENTIFY_AT from the
    declaration (world parameters), then ``settings`` (which win)."""
    p = declared_parameters()
    game = {
        "step_limit": int(p["STEP_LIMIT"]),
        "role_block": int(p["ROLE_BLOCK"]),
        "nu": float(p["NU"]),
        "threshold": float(p["IDENTIFY_AT"]),
    }
    return AgentConfig(**{**game, **settings})


@lru_cache(maxsize=128)
def canonical_world(**world_parameters: Any) -> fmdp.StructuredMDP:
    """The game world the agents play (delayer adversary 1, retriever adversary 2: they redraw the roles by relabelling).
    Loaded once per process and set of parameters (a model is frozen; the estimating runs ask for the same worlds again)."""
    return fmdp.make("deictic_game", **{**world_parameters, "DELAYER": 1, "RETRIEVER": 2})


def game_kernels(**world_parameters: Any) -> AgentKernels:
    """:func:`canonical_world`, its schema and option MDP, compiled for the agents (able to reload
    the world with other parameters, for the readings with unknown option parameters)."""
    return AgentKernels(canonical_world(**world_parameters), SCHEMA, lambda **other: canonical_world(**{**world_parameters, **other}))
