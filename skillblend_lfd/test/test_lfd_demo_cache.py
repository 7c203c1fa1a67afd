"""Validated demo cache: same arrays as the bag, used only while the bag is unchanged, never pickled."""
import numpy as np
import pytest

from skillblend_driver import ur5e
from skillblend_lfd import demo_cache
from skillblend_lfd.bag_io import BagError, read_demo_bag, write_demo_bag


def demo_bag(path, n=200):
    t = np.arange(n) * 0.002
    q = ur5e.HOME + np.outer(np.sin(t), np.linspace(0.1, 0.6, 6))
    p, quat = ur5e.flange_pose(q)
    write_demo_bag(path, t, q, p, quat, np.outer(t, np.ones(6)), skill='up', demo_id='3')
    return path


def same(a, b):
    return all(np.array_equal(getattr(a, k), getattr(b, k)) for k in
               ('t', 'q', 'tcp_t', 'tcp_position', 'tcp_quaternion', 'wrench_t', 'wrench')) and \
        a.joint_names == b.joint_names and a.custom == b.custom and a.skill == b.skill and a.demo_id == b.demo_id


def test_first_read_writes_the_cache_and_later_reads_return_the_same_demo(tmp_path, monkeypatch):
    bag = demo_bag(tmp_path / 'bag')
    first = demo_cache.read_demo(bag)
    assert (bag / demo_cache.CACHE_NAME).is_file()
    assert same(first, read_demo_bag(bag))
    # A second read does not touch the bag's storage: it comes from the cache.
    monkeypatch.setattr(demo_cache, 'read_demo_bag', lambda *a, **k: pytest.fail('bag read again'))
    assert same(demo_cache.read_demo(bag), first)
    with np.load(bag / demo_cache.CACHE_NAME, allow_pickle=False) as z:   # plain arrays only
        assert z['sha256'][0] == demo_cache.content_hash(bag)


def test_a_changed_bag_is_read_again(tmp_path):
    bag = demo_bag(tmp_path / 'bag')
    demo_cache.read_demo(bag)
    other = demo_bag(tmp_path / 'other', n=300)
    storage = next(bag.glob('*.mcap'))
    storage.write_bytes(next(other.glob('*.mcap')).read_bytes())     # same name, new content
    assert len(demo_cache.read_demo(bag).t) == 300


def test_a_corrupt_or_foreign_cache_is_ignored(tmp_path):
    bag = demo_bag(tmp_path / 'bag')
    expected = read_demo_bag(bag)
    (bag / demo_cache.CACHE_NAME).write_bytes(b'not an npz')
    assert same(demo_cache.read_demo(bag), expected)
    # A cache whose arrays fail the demo checks (valid hash, NaN samples) is not used either.
    good = demo_cache._to_arrays(expected, demo_cache.content_hash(bag))
    good['q'] = good['q'].copy()
    good['q'][5, 0] = np.nan
    np.savez(bag / demo_cache.CACHE_NAME, **good)
    assert demo_cache.load(bag, demo_cache.content_hash(bag)) is None
    assert same(demo_cache.read_demo(bag), expected)


def test_a_bag_folder_that_cannot_be_written_is_read_without_a_cache(tmp_path, monkeypatch):
    bag = demo_bag(tmp_path / 'bag')

    def refuse(path, data):
        raise PermissionError(13, 'Permission denied', str(path))

    monkeypatch.setattr(demo_cache, 'atomic_write', refuse)
    assert same(demo_cache.read_demo(bag), read_demo_bag(bag))
    assert not (bag / demo_cache.CACHE_NAME).exists()


def test_not_a_bag_raises_the_reader_error(tmp_path):
    with pytest.raises(BagError, match='metadata.yaml'):
        demo_cache.read_demo(tmp_path)
