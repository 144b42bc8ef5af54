"""Gymnasium ids of the bundled scenarios, registered on import of `rimp_arm.env` when
Gymnasium (the optional extra `rimp-arm[gym]`) is installed; without it nothing is
registered and nothing fails."""

from __future__ import annotations

from rimp_arm.config.scenario import bundled

NAMESPACE = "rimp_arm"
VERSION = 0


def env_id(scenario: str) -> str:
    """ "rimp_arm/PressureDrop-v0" for the bundled scenario "pressure_drop"."""
    camel = "".join(part.capitalize() for part in scenario.split("_"))
    return f"{NAMESPACE}/{camel}-v{VERSION}"


#: Gymnasium id -> bundled scenario, one per scenario file (scenarios/*.toml)
ENV_IDS: dict[str, str] = {env_id(name): name for name in bundled()}


def register_gymnasium() -> list[str]:
    """Register ENV_IDS with Gymnasium (once; a second import registers nothing); returns
    the ids registered now, [] without Gymnasium."""
    try:
        import gymnasium
    except ImportError:
        return []
    done = []
    for gym_id, scenario in ENV_IDS.items():
        if gym_id in gymnasium.registry:
            continue
        gymnasium.register(
            gym_id,
            entry_point="rimp_arm.env._gym:RimpGymEnv",
            vector_entry_point="rimp_arm.env._vec:RimpVecEnv",
            # the environment ends its episodes itself, at the scenario's duration (which
            # overrides may change): no TimeLimit wrapper
            max_episode_steps=None,
            kwargs={"scenario": scenario},
        )
        done.append(gym_id)
    return done
