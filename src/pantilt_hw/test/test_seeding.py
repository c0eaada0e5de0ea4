from pantilt_hw.drivers.sim import SimDriver
from pantilt_hw.seeding import simulator_seeds


def test_seeds_are_reproducible_and_distinct():
    assert simulator_seeds(7) == simulator_seeds(7)
    assert simulator_seeds(7) != simulator_seeds(8)
    plant_seed, scene_seed = simulator_seeds(7)
    assert plant_seed != scene_seed


def test_sim_driver_uses_the_shared_derivation():
    driver = SimDriver(seed=11)
    driver.open()
    try:
        assert driver.plant.seed == simulator_seeds(11)[0]
    finally:
        driver.close()
