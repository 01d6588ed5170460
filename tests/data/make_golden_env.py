"""Regenerate ``golden_env.csv``: a short trajectory of the Rust env through Python.

Run only when the physics is meant to change (`python tests/data/make_golden_env.py`); the
Rust test ``crates/mrd-core/tests/golden_env.rs`` and ``tests/test_env_golden.py`` must then
reproduce the new file to the bit.
"""

from __future__ import annotations

from pathlib import Path

from mrd import _core, default_config
from mrd.io import atomic_open

SEED, INDEX, STEPS = 7, 2, 500
ENV = {"episode_duration_s": 0.3, "warmup_s": 0.05, "randomization": 0.2, "road_classes": "BCD", "observation": "paper"}
#: The reward's arithmetic is pinned, not the defaults (the Rust test sets the same).
REWARD = {"deflection_scale_m": 0.08, "tire_load_scale_n": 3531.6, "form": "absolute"}


def action(k: int) -> int:
    """The fixed action sequence (also written in the Rust test)."""
    return (k * 5 + 3) % 7


def main() -> None:
    cfg = default_config()
    cfg["env"].update(ENV)
    cfg["reward"].update(REWARD)
    env = _core.Env(cfg, SEED, INDEX)
    env.reset(SEED)
    path = Path(__file__).with_name("golden_env.csv")
    with atomic_open(path) as f:
        f.write(
            f"# seed={SEED} index={INDEX} episode_steps=300 warmup_steps=50 randomization=0.2 road_classes=BCD "
            f"deflection_scale_m={REWARD['deflection_scale_m']} tire_load_scale_n={REWARD['tire_load_scale_n']}; "
            "default config otherwise (reward scales as given, the defaults when the trajectory was recorded); "
            "actions (5k+3) mod 7; reset after truncation\n"
        )
        f.write("step,action,obs0,obs1,obs2,obs3,reward,term0,term1,term2,term3,truncated,current_a\n")
        for k in range(STEPS):
            a = action(k)
            obs, reward, _, truncated, terms, current = env.step(a)
            cells = [str(k), str(a), *[repr(float(x)) for x in obs], repr(reward), *[repr(float(t)) for t in terms]]
            cells += [str(int(truncated)), repr(current)]
            f.write(",".join(cells) + "\n")
            if truncated:
                env.reset(None)


if __name__ == "__main__":
    main()
