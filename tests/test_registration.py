"""fmdp's Gymnasium ids exist whatever the order of the imports, and with none at all (``fmdp:``).

Each case runs in a fresh interpreter: registration happens at import time, which the test
process has long passed.
"""

import pytest
from helpers import run_python

CASES = {
    "no import: Gymnasium's module:id": "import gymnasium; env = gymnasium.make('fmdp:fmdp/sysadmin-v0')",
    "fmdp, then gymnasium": "import fmdp, gymnasium; env = gymnasium.make('fmdp/sysadmin-v0')",
    "gymnasium, then fmdp": "import gymnasium, fmdp; env = gymnasium.make('fmdp/sysadmin-v0')",
    "gymnasium, then domains": "import gymnasium, domains; env = gymnasium.make('fmdp/DeicticGame-v0')",
    "gymnasium, then inference": "import gymnasium, inference; env = gymnasium.make('fmdp/coffee_robot-v0')",
    "gymnasium, then a game module": "import gymnasium; from domains.deictic_game import env as _; env = gymnasium.make('fmdp/DeicticGame-v0')",
    "any domain by name": "import gymnasium; env = gymnasium.make('fmdp:fmdp/FactoredMDP-v0', domain='pursuit')",
}


@pytest.mark.parametrize("code", CASES.values(), ids=CASES.keys())
def test_an_fmdp_id_is_made_in_a_fresh_interpreter(code):
    run = run_python(code + "; obs, info = env.reset(seed=0); env.step(int(info['action_mask'].argmax())); print(env.spec.id)")
    assert run.returncode == 0, run.stderr[-1500:]
    assert run.stderr == "", run.stderr  # no warning either


def test_every_registered_domain_has_an_id_with_its_horizon():
    run = run_python(
        "import gymnasium, fmdp\nfrom fmdp.env.registration import fmdp_ids\n"
        "print(fmdp_ids()); print([(n, gymnasium.spec(f'fmdp/{n}-v0').max_episode_steps, fmdp.make(n).horizon) for n in fmdp.domain_names()])"
    )
    assert run.returncode == 0, run.stderr
    ids, horizons = map(eval, run.stdout.splitlines())
    assert {"fmdp/FactoredMDP-v0", "fmdp/DeicticGame-v0"} <= set(ids) and len(horizons) >= 4
    assert all(f"fmdp/{name}-v0" in ids and steps == horizon for name, steps, horizon in horizons), horizons


def test_import_fmdp_does_not_import_gymnasium():
    run = run_python("import sys, fmdp; print('gymnasium' in sys.modules)")
    assert run.returncode == 0 and run.stdout.strip() == "False", run.stdout + run.stderr


def test_an_unknown_fmdp_id_gets_gymnasiums_suggestion():
    run = run_python("import gymnasium; gymnasium.make('fmdp:fmdp/sysadmn-v0')")
    assert run.returncode != 0 and "Did you mean: `sysadmin`?" in run.stderr.splitlines()[-1]
