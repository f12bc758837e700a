"""Ctrl-C during a first-use model build keeps the rendered views: the next build resumes after them
and gives the model an uninterrupted build gives; a partial file of other settings or another format
is discarded."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from avr_nodes.core.model_build import PARTIAL_FORMAT, build_model, load_partial
from support.nodes_harness import CLASSES, SPACE, render

AZIMUTHS = np.arange(0.0, 360.0, 20.0)  # 18 views per class, 54 in all


class CountingRender:
    """The synthetic renderer, counting its calls; ``stop_after`` calls, then Ctrl-C."""

    def __init__(self, stop_after: int | None = None) -> None:
        self.calls, self.stop_after = 0, stop_after

    def __call__(self, name: str, pose: np.ndarray) -> np.ndarray:
        if self.stop_after is not None and self.calls >= self.stop_after:
            raise KeyboardInterrupt
        self.calls += 1
        return render(name, pose)


def _build(r: CountingRender, partial: Path | None, n_components: int = 4):
    return build_model(r, CLASSES, SPACE, AZIMUTHS, extractor="pca", n_components=n_components, n_noisy=2, rng=3,
                       progress=False, partial=partial)


def test_an_interrupted_build_keeps_its_views_and_the_next_one_resumes_to_the_same_model(tmp_path: Path) -> None:
    whole = _build(CountingRender(), None)
    partial = tmp_path / "m.partial.npz"
    with pytest.raises(KeyboardInterrupt):
        _build(CountingRender(stop_after=25), partial)  # inside the second class
    with np.load(partial, allow_pickle=False) as z:
        assert int(z["format_version"]) == PARTIAL_FORMAT and list(z["counts"]) == [18, 7, 0]
    with pytest.raises(KeyboardInterrupt):
        _build(CountingRender(stop_after=10), partial)  # interrupted again: the file grows
    with np.load(partial, allow_pickle=False) as z:
        assert list(z["counts"]) == [18, 17, 0]
    again = CountingRender()
    model = _build(again, partial)
    assert again.calls == 54 - 35  # only the views not rendered before
    assert not partial.exists()  # a finished build removes it
    assert model.checksum == whole.checksum
    np.testing.assert_array_equal(model.features, whole.features)
    np.testing.assert_array_equal(model.stat_cov, whole.stat_cov)


def test_a_partial_build_of_other_settings_or_format_is_discarded(tmp_path: Path) -> None:
    partial = tmp_path / "m.partial.npz"
    with pytest.raises(KeyboardInterrupt):
        _build(CountingRender(stop_after=20), partial)
    other = CountingRender()
    _build(other, partial, n_components=5)  # other inputs: every view rendered anew
    assert other.calls == 54 and not partial.exists()
    with pytest.raises(KeyboardInterrupt):
        _build(CountingRender(stop_after=20), partial)
    with np.load(partial, allow_pickle=False) as z:
        arrays = dict(z)
    np.savez(partial, **{**arrays, "format_version": np.array(PARTIAL_FORMAT + 1)})
    assert load_partial(partial, str(arrays["key"]), 3, 18) == [[], [], []] and not partial.exists()
    partial.write_bytes(b"not a zip")  # a file cut short: discarded, not an error
    assert load_partial(partial, "k", 3, 18) == [[], [], []] and not partial.exists()
