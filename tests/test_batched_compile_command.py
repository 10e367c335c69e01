"""``highway-lc compile``: the batched kernels compiled (or found cached) ahead of the first run."""

from __future__ import annotations

import pytest

from highway_lc.backends.batched import kernel_cache
from highway_lc.cli import main


def test_compile_warms_the_named_variant_and_says_where(capsys):
    assert main(["compile", "--variants", "serial-plain"]) == 0
    err = capsys.readouterr().err
    assert "serial-plain: " in err and str(kernel_cache.cache_dir()) in err
    assert kernel_cache.is_warm("serial-plain")


def test_an_unknown_variant_is_refused_by_name(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["compile", "--variants", "gpu"])
    last = capsys.readouterr().err.strip().splitlines()[-1]  # argparse's usage, then its error line
    assert exit_.value.code == 2 and "invalid choice: 'gpu'" in last
