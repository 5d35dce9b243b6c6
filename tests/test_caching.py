"""The bounded keyed cache (thbcad.caching) used for per-space values: made once per key, least recently used
dropped first."""

from thbcad.caching import KeyedCache


def test_values_are_made_once_and_the_least_recently_used_goes_first():
    made = []

    def maker(key):
        return lambda: made.append(key) or key * 10

    cache = KeyedCache(2)
    assert cache.get(1, maker(1)) == 10 and cache.get(2, maker(2)) == 20
    assert cache.get(1, maker(1)) == 10 and made == [1, 2]  # kept, and 1 is now the most recent
    assert cache.get(3, maker(3)) == 30  # drops 2, the least recently used
    assert cache.get(1, maker(1)) == 10 and made == [1, 2, 3]
    assert cache.get(2, maker(2)) == 20 and made == [1, 2, 3, 2]
