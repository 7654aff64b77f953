"""fmdp's Gymnasium ids, registered the moment both fmdp and Gymnasium are imported.

Gymnasium 1.0 dropped the ``gymnasium.envs`` plugin entry point that Gym 0.22–0.29 read at
import time; a package's environments now exist once the package is imported (``import ale_py``)
or when the id names its module (``gymnasium.make("ale_py:ALE/Pong-v5")``).  fmdp follows that
convention without making ``import fmdp`` pay for Gymnasium: ``import fmdp`` (or any module of
fmdp, ``domains`` or ``inference``) installs :class:`_AfterImport`, a one-shot import hook that
registers the ids as soon as ``gymnasium`` finishes importing (at once when it already has):

- ``fmdp/FactoredMDP-v0``: any domain, ``gymnasium.make("fmdp/FactoredMDP-v0", domain=...)``;
  every id also has a native vector environment (``gymnasium.make_vec(id, num_envs=N, ...)``);
- ``fmdp/NAME-v0`` for every registered TOML domain (its horizon as ``max_episode_steps``);
- the ids plugins declare with :func:`register_environment` (``fmdp/DeicticGame-v0``).

So ``import fmdp, gymnasium`` in either order, or ``gymnasium.make("fmdp:fmdp/NAME-v0")`` with no
import at all, finds them.  Registration never imports an environment's module (entry points
are ``"module:Class"`` strings) and never raises into ``import gymnasium``: a plugin that fails is
reported as one warning.
"""

from __future__ import annotations

import importlib.abc
import importlib.util
import sys
import warnings
from dataclasses import dataclass, field
from typing import Any

__all__ = ["GENERIC_ID", "NAMESPACE", "register_environment", "fmdp_ids", "install", "register_envs"]

NAMESPACE = "fmdp"
GENERIC_ID = f"{NAMESPACE}/FactoredMDP-v0"
GENERIC_ENTRY_POINT = "fmdp.env.environment:FactoredMDPEnv"
GENERIC_VECTOR_ENTRY_POINT = "fmdp.env.vector:FactoredMDPVectorEnv"


@dataclass(frozen=True)
class EnvironmentSpec:
    """One id a plugin declares: Gymnasium's ``register`` arguments, kept until Gymnasium loads."""

    id: str
    entry_point: str
    max_episode_steps: int | None = None
    kwargs: dict[str, Any] = field(default_factory=dict)
    vector_entry_point: str | None = None


_DECLARED: dict[str, EnvironmentSpec] = {}


def register_environment(
    env_id: str, entry_point: str, max_episode_steps: int | None = None, vector_entry_point: str | None = None, **kwargs: Any
) -> None:
    """Declare a Gymnasium id (``"fmdp/NAME-v0"``, entry points ``"module:Class"`` for the single and,
    optionally, the native vector environment), registered with Gymnasium when it loads (at once if it has)."""
    if not env_id.startswith(f"{NAMESPACE}/"):
        raise ValueError(f"environment id {env_id!r}: expected an id in the {NAMESPACE}/ namespace")
    _DECLARED[env_id] = EnvironmentSpec(env_id, entry_point, max_episode_steps, dict(kwargs), vector_entry_point)
    if "gymnasium" in sys.modules:
        _register(_DECLARED[env_id])


def _domain_specs() -> list[EnvironmentSpec]:
    """``fmdp/NAME-v0`` for every registered TOML domain not yet registered, its horizon read from
    the file (not loaded; each file once, whatever the number of ``install()`` calls)."""
    import tomllib

    import gymnasium

    from fmdp.formats.catalog import domain_names, domain_path

    specs = []
    for name in domain_names():
        path = domain_path(name)
        if path.suffix != ".toml" or f"{NAMESPACE}/{name}-v0" in gymnasium.registry:
            continue
        data = tomllib.loads(path.read_text(encoding="utf-8"))
        horizon = data.get("domain", {}).get("horizon")
        horizon = data.get("parameters", {}).get(horizon, horizon) if isinstance(horizon, str) else horizon
        specs.append(
            EnvironmentSpec(
                f"{NAMESPACE}/{name}-v0",
                GENERIC_ENTRY_POINT,
                horizon if isinstance(horizon, int) else None,
                {"domain": name},
                GENERIC_VECTOR_ENTRY_POINT,
            )
        )
    return specs


def _register(spec: EnvironmentSpec) -> None:
    import gymnasium

    if spec.id not in gymnasium.registry:
        gymnasium.register(
            id=spec.id,
            entry_point=spec.entry_point,
            max_episode_steps=spec.max_episode_steps,
            kwargs=dict(spec.kwargs),
            vector_entry_point=spec.vector_entry_point,
        )


def register_envs() -> None:
    """Register every fmdp id with Gymnasium (idempotent; the plugins are loaded first)."""
    from fmdp.formats.catalog import load_plugins

    _register(EnvironmentSpec(GENERIC_ID, GENERIC_ENTRY_POINT, vector_entry_point=GENERIC_VECTOR_ENTRY_POINT))
    load_plugins()  # plugins declare their domains and ids
    for spec in [*_domain_specs(), *_DECLARED.values()]:
        _register(spec)


def fmdp_ids() -> list[str]:
    """Every fmdp id Gymnasium knows (after registering them)."""
    import gymnasium

    register_envs()
    return sorted(i for i in gymnasium.registry if i.startswith(f"{NAMESPACE}/"))


def _register_quietly() -> None:
    try:
        register_envs()
    except Exception as error:  # never break `import gymnasium`: say what failed, in one line
        warnings.warn(f"fmdp: its Gymnasium ids could not be registered: {type(error).__name__}: {error}", RuntimeWarning, stacklevel=2)


class _AfterImport(importlib.abc.MetaPathFinder):
    """Runs ``callback`` once, right after the module ``name`` finishes executing."""

    def __init__(self, name: str, callback) -> None:
        self.name, self.callback = name, callback

    def find_spec(self, fullname, path=None, target=None):
        if fullname != self.name:
            return None
        sys.meta_path.remove(self)  # one shot; and let the other finders find the real module
        spec = importlib.util.find_spec(fullname)
        if spec is None or spec.loader is None or not hasattr(spec.loader, "exec_module"):
            return spec
        loader, callback = spec.loader, self.callback

        class _Then(importlib.abc.Loader):
            """The module's own loader (resources, is_package, …), with the callback after exec."""

            def __getattr__(self, attribute):
                return getattr(loader, attribute)

            def create_module(self, spec):
                return loader.create_module(spec)

            def exec_module(self, module):
                loader.exec_module(module)
                callback()

        spec.loader = _Then()
        return spec


def install() -> None:
    """Register the ids now if Gymnasium is imported, else the moment it is.

    Called at the end of ``fmdp/__init__`` and of each plugin package's ``__init__`` (a plugin
    imported after Gymnasium registers its ids once it is itself initialised)."""
    if "gymnasium" in sys.modules:
        _register_quietly()
    elif not any(isinstance(f, _AfterImport) for f in sys.meta_path):
        sys.meta_path.insert(0, _AfterImport("gymnasium", _register_quietly))
