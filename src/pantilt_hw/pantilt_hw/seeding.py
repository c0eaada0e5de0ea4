"""One derivation of the simulator's random seeds, shared by the sim driver and the in-process harness.

The same scenario seed must give the same RVDT noise and the same camera noise whether the simulator runs
inside the hardware node or in the experiment harness, so both derive their generators' seeds here.
"""

from __future__ import annotations

import numpy as np


def simulator_seeds(seed: int | None) -> tuple[int, int]:
    """Seeds of the plant's (RVDT noise) and the scene's (image noise) generators for a run seed.

    Args:
        seed: the run's seed (None: fresh entropy).

    Returns:
        ``(plant_seed, scene_seed)``.
    """
    plant, scene = np.random.SeedSequence(seed).spawn(2)
    return int(plant.generate_state(1)[0]), int(scene.generate_state(1)[0])
