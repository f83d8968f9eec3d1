"""numpy backend == pybullet backend on random rollouts (observations and collision flags)."""

import numpy as np

from sim.world import NavWorld


def test_numpy_and_pybullet_agree(layout):
    fast = NavWorld(layout, 1, backend="numpy")
    ref = NavWorld(layout, 1, backend="bullet")
    rng = np.random.default_rng(11)
    idx = np.zeros(1, dtype=np.int64)
    place_rng = np.random.default_rng(12)
    placement = fast.placer.training(place_rng, 1)
    np.testing.assert_allclose(fast.place(idx, placement), ref.place(idx, placement), atol=1e-4)
    worst, collisions, episodes = 0.0, 0, 1
    for _ in range(1000):
        action = rng.uniform([0.0, -1.0], [0.25, 1.0], (1, 2))
        a, b = fast.step(action), ref.step(action)
        worst = max(worst, float(np.max(np.abs(a.obs - b.obs))))
        np.testing.assert_array_equal(a.outcome, b.outcome)
        np.testing.assert_array_equal(a.terminated, b.terminated)
        if a.terminated[0] or a.truncated[0]:
            collisions += int(a.outcome[0] == 2)
            episodes += 1
            placement = fast.placer.training(place_rng, 1)
            fast.place(idx, placement)
            ref.place(idx, placement)
    ref.close()
    print(f"{layout.name}: max obs diff {worst:.2e}, {collisions} collisions / {episodes}")
    assert worst <= 1e-4, f"max |obs difference| {worst:.2e}"
    assert collisions >= 5 and episodes >= 10  # the rollouts did exercise collisions
