"""Every slow test says why it is not in the default suite (the check in ``tests/conftest.py``)."""

from __future__ import annotations

import pytest
from conftest import pytest_collection_modifyitems


class _Item:
    def __init__(self, nodeid: str, mark: pytest.MarkDecorator):
        self.nodeid, self._mark = nodeid, mark.mark

    def iter_markers(self, name: str):
        return iter([self._mark] if self._mark.name == name else [])


def test_a_slow_marker_without_a_reason_fails_the_collection():
    items = [
        _Item("tests/test_a.py::test_x[1]", pytest.mark.slow),
        _Item("tests/test_a.py::test_y", pytest.mark.slow(reason="ten minutes")),
    ]
    with pytest.raises(pytest.UsageError, match=r"tests/test_a.py::test_x$"):
        pytest_collection_modifyitems(None, items)


def test_slow_markers_with_reasons_pass():
    pytest_collection_modifyitems(None, [_Item("tests/test_a.py::test_y", pytest.mark.slow(reason="ten minutes"))])
