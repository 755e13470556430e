"""The live service keeps designed pre-filter banks across restarts."""

import numpy as np

from companion.prefilter.design import BankConfig, design_bank, use_design_store
from companion.service.design_store import DirectoryStore


def _taps(bank):
    return [np.asarray(f.taps) for f in bank.filters]


def test_a_stored_design_is_reused_and_equal(tmp_path):
    store = DirectoryStore(tmp_path / "cache")
    try:
        use_design_store(store)
        first = design_bank(43.0, BankConfig())
        files = list((tmp_path / "cache").glob("*.bank"))
        assert len(files) == 1
        use_design_store(store)  # a "restart": the in-process cache is gone
        calls = []
        original_get = store.get
        store.get = lambda key: calls.append(key) or original_get(key)
        second = design_bank(43.0, BankConfig())
        assert calls and second is not first
        assert all(np.array_equal(a, b) for a, b in zip(_taps(first), _taps(second)))
        assert second.sample_rate_hz == first.sample_rate_hz == 43.0
    finally:
        use_design_store(None)


def test_a_damaged_entry_is_designed_again(tmp_path):
    store = DirectoryStore(tmp_path)
    try:
        use_design_store(store)
        good = design_bank(43.0, BankConfig())
        (entry,) = tmp_path.glob("*.bank")
        entry.write_bytes(b"not a bank")
        use_design_store(store)
        again = design_bank(43.0, BankConfig())
        assert all(np.array_equal(a, b) for a, b in zip(_taps(good), _taps(again)))
        assert entry.read_bytes() != b"not a bank"  # rewritten
    finally:
        use_design_store(None)


def test_an_unwritable_store_only_costs_the_cache(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    store = DirectoryStore(blocker / "sub")  # cannot mkdir under a file
    try:
        use_design_store(store)
        bank = design_bank(43.0, BankConfig())
        assert bank.filters and store.errors >= 1  # counted (read and write), not raised
    finally:
        use_design_store(None)
