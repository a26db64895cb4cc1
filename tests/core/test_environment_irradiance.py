"""The environment map's irradiance table (core.environment_irradiance): its tiled convolution
against a float64 reference, the finer table built on the coarser one's nodes, and the tables
kept across renders."""
import numpy as np

from core import environment_irradiance as ei


def cells(n=5000, seed=0):
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1)[:, None]
    return d, rng.random(n) ** 4  # a few bright cells among many dim ones


def test_tiled_convolution_matches_float64_at_every_tile_shape():
    d, w = cells()
    n = ei._table_normals(16).reshape(-1, 3)
    exact = np.maximum(n @ d.T, 0.0) @ w
    for block, part in ((32, 2048), (7, 333), (1, 5000), (600, 64)):  # ragged last tiles too
        got = ei._convolve(n, d, w, block=block, part=part)
        assert np.max(np.abs(got - exact)) <= 2e-6 * exact.max(), (block, part)


def test_a_finer_table_on_the_coarser_nodes_equals_a_table_built_alone(monkeypatch):
    """With a tolerance the 32-row table misses and the 64-row one meets (so the 64-row table is
    built on the 32-row one's nodes), the result equals the 64-row table built from scratch."""
    d, w = cells(20000)
    exact = ei._convolve(ei._table_normals(64).reshape(-1, 3), d, w).reshape(65, 129)
    monkeypatch.setattr(ei, "ENV_PEAKS", 0)
    sizes = []
    convolve = ei._convolve
    monkeypatch.setattr(ei, "_convolve", lambda n, *a, **k: sizes.append(len(n)) or convolve(n, *a, **k))
    for tolerance in (1e-2, 3e-3, 1e-3, 3e-4):
        monkeypatch.setattr(ei, "ENV_TOLERANCE", tolerance)
        sizes.clear()
        env = ei._fit(d, w)
        if env is not None and env.table.shape == (65, 129):
            break
    else:
        raise AssertionError("no tolerance made the 64-row table the first to pass")
    assert sizes == [1024, 33 * 65, 65 * 129 - 33 * 65], "test normals, the 32-row table, the new nodes"
    monkeypatch.setattr(ei, "ENV_TABLES", (64,))
    alone = ei._fit(d, w)
    assert alone is not None and np.array_equal(alone.table, exact)
    assert np.max(np.abs(env.table - exact)) <= 1e-12 * exact.max()


def test_tables_are_kept_across_renders_and_keyed_by_the_map_and_constants(monkeypatch):
    calls = []
    fit = ei._fit
    monkeypatch.setattr(ei, "_fit", lambda d, w: calls.append(len(d)) or fit(d, w))
    monkeypatch.setattr(ei, "_TABLES", type(ei._TABLES)())
    d, w = cells(3000, seed=1)
    monkeypatch.setattr(ei, "map_cells", lambda scene, channel=None: (d, w * (1 + (channel or 0))))
    monkeypatch.setattr("core.environment.has_environment", lambda scene: True)
    a = ei.environment_irradiance(None, 0)
    b = ei.environment_irradiance(None, 0)
    assert len(calls) == 1 and b is a, "the same map's table is reused"
    ei.environment_irradiance(None, 1)
    assert len(calls) == 2, "another channel's cells are another table"
    monkeypatch.setattr(ei, "ENV_PEAKS", 0)
    ei.environment_irradiance(None, 0)
    assert len(calls) == 3, "other constants are another table"
    for c in range(ei.TABLES_KEPT + 2):
        monkeypatch.setattr(ei, "map_cells", lambda scene, channel=None, c=c: (d, w + c))
        ei.environment_irradiance(None, 0)
    assert len(ei._TABLES) == ei.TABLES_KEPT, "bounded"
