"""The comparison's index figure is readable: its labels fit and do not overlap."""

from __future__ import annotations

import pytest

from ssmm_pin.viz import figures


@pytest.mark.parametrize(
    ("value", "label"), [(61816.6, "61.8k"), (6782.9, "6.78k"), (0.0977, "0.0977"), (176.0, "176"), (2.5e6, "2.5M")]
)
def test_bar_values_are_short_and_without_an_exponent(value, label):
    assert figures.bar_value(value) == label


def test_index_figure_labels_fit_the_figure_and_do_not_overlap(tmp_path, monkeypatch):
    """Four controllers with the indices' real magnitudes (C_u_b ~6e4, C_zeta_a ~5e-3): every
    panel title lies inside the figure, and no two bar labels of a panel overlap."""
    drawn = []
    monkeypatch.setattr(figures, "save_figure", lambda fig, path: drawn.append(fig) or path)
    base = {
        "C_zeta_b": 0.0977, "C_u_b": 61816.6, "C_tot_b": 6782.9, "C_zeta_a": 0.0214, "C_u_a": 175.7,
        "C_tot_a": 47.3, "du_tau_b": 0.826, "du_F_b": 0.0727, "du_a": 0.0437,
    }  # fmt: skip
    scale = {"pid": 1.0, "nmpc": 1.02, "rnmpc": 1.021, "ofnmpc": 1.005}
    metrics = {n: {k: v * s for k, v in base.items()} for n, s in scale.items()}
    figures.metrics_figure(metrics, tmp_path / "indices.png", "circle-disturbance")
    (fig,) = drawn
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    page = fig.bbox
    for ax in fig.axes:
        title = ax.title.get_window_extent(renderer)
        assert page.x0 <= title.x0 and title.x1 <= page.x1, f"title {ax.get_title()!r} leaves the figure"
        labels = sorted((t.get_window_extent(renderer) for t in ax.texts if t.get_text()), key=lambda b: b.x0)
        for left, right in zip(labels, labels[1:]):
            overlap = left.x1 > right.x0 and left.y0 < right.y1 and right.y0 < left.y1
            assert not overlap, f"bar labels overlap in {ax.get_title()!r}"
