"""The prior map's structure cached on disk by the map file's hash (``paloc.engine.map_cache``)."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from paloc.engine import map_cache
from paloc.engine.config_loader import load_config
from paloc.engine.inputs import prior_map
from paloc.engine.prior_map import PriorMap
from paloc.io.point_clouds import write_pcd as write_map


def _room(rng: np.random.Generator, n: int = 20_000) -> np.ndarray:
    """Floor and four walls of a 6 x 4 x 3 m room, 1 cm noise."""
    u = rng.uniform(size=(n, 2))
    side = rng.integers(0, 5, n)
    pts = np.zeros((n, 3))
    pts[side == 0] = np.c_[u[side == 0] * [6, 4], np.zeros((side == 0).sum())]
    for k, (axis, value) in enumerate([(0, 0.0), (0, 6.0), (1, 0.0), (1, 4.0)], start=1):
        m = side == k
        other = 1 - axis
        pts[m, axis] = value
        pts[m, other] = u[m, 0] * (6 if other == 0 else 4)
        pts[m, 2] = u[m, 1] * 3
    return pts + rng.normal(scale=0.01, size=pts.shape)


@pytest.fixture
def map_file(tmp_path):
    path = tmp_path / "room.pcd"
    write_map(path, _room(np.random.default_rng(0)))
    return path


@pytest.fixture
def cache(tmp_path, monkeypatch):
    root = tmp_path / "cache"
    monkeypatch.setenv("PALOC_MAP_CACHE", str(root))
    return root


def test_a_map_rebuilt_from_its_arrays_answers_every_query_the_same():
    rng = np.random.default_rng(1)
    built = PriorMap(_room(rng), 0.1)
    again = PriorMap.from_arrays(*built.arrays())
    query = rng.uniform([-1, -1, -1], [7, 5, 4], size=(5000, 3))
    assert all(
        np.array_equal(a, b)
        for a, b in zip(built.nearest(query), again.nearest(query), strict=True)
    )
    assert np.array_equal(built.points, again.points)
    assert np.array_equal(built.normals, again.normals)
    assert np.array_equal(built.has_normal, again.has_normal)


def test_the_second_open_of_a_map_comes_from_the_cache(map_file, cache):
    cfg = load_config(None, None)
    first, built, info1 = prior_map(map_file, cfg)
    second, cached, info2 = prior_map(map_file, cfg)
    assert (info1["hit"], info2["hit"]) == (False, True)
    assert info1["key"] == info2["key"] and (cache / info1["key"] / "meta.json").is_file()
    for a, b in zip(first.arrays(), second.arrays(), strict=True):
        assert np.array_equal(a, b)
    assert np.array_equal(built[0], cached[0]) and built[1:] == cached[1:]


def test_the_key_follows_the_file_bytes_and_the_build_parameters(map_file, cache):
    cfg = load_config(None, None)
    key = map_cache.cache_key(map_file, cfg.map_factor)
    coarser = cfg.map_factor.model_copy(update={"map_voxel": cfg.map_factor.map_voxel * 2})
    assert map_cache.cache_key(map_file, coarser) != key
    write_map(map_file, _room(np.random.default_rng(2)))
    assert map_cache.cache_key(map_file, cfg.map_factor) != key


def test_a_damaged_entry_is_rebuilt_not_trusted(map_file, cache, caplog):
    cfg = load_config(None, None)
    _, _, info = prior_map(map_file, cfg)
    normals = cache / info["key"] / "cloud_normals.npy"
    normals.write_bytes(normals.read_bytes()[:200])
    with caplog.at_level(logging.WARNING):
        _, _, again = prior_map(map_file, cfg)
    assert again["hit"] is False and "damaged" in caplog.text
    _, _, third = prior_map(map_file, cfg)
    assert third["hit"] is True


def test_the_cache_can_be_switched_off(map_file, tmp_path, monkeypatch):
    monkeypatch.setenv("PALOC_MAP_CACHE", "off")
    cfg = load_config(None, None)
    assert [prior_map(map_file, cfg)[2]["hit"] for _ in range(2)] == [False, False]


def test_the_least_recently_used_maps_go_when_the_cache_is_full(map_file, cache, tmp_path):
    cfg = load_config(None, None)
    _, _, old = prior_map(map_file, cfg)
    other = tmp_path / "other.pcd"
    write_map(other, _room(np.random.default_rng(3)))
    _, _, new = prior_map(other, cfg)
    entry_gb = sum(f.stat().st_size for f in (cache / new["key"]).iterdir()) / 1e9
    map_cache.evict(cache, limit_gb=entry_gb * 1.5)
    assert (cache / new["key"]).is_dir() and not (cache / old["key"]).exists()


def test_an_unchanged_map_is_hashed_once(map_file, cache, monkeypatch):
    cfg = load_config(None, None)
    key = map_cache.cache_key(map_file, cfg.map_factor, cache)
    monkeypatch.setattr(map_cache.hashlib, "file_digest", None)  # hashing again would fail
    assert map_cache.cache_key(map_file, cfg.map_factor, cache) == key
