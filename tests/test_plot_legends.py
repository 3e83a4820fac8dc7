"""Legends sit outside the data: no legend box overlaps the axes it labels."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
from test_viz import fake_result

from fjr_pin.viz import plots


@pytest.fixture
def figures(monkeypatch: pytest.MonkeyPatch) -> list[Any]:
    """Every figure the plot functions save, drawn."""
    kept: list[Any] = []
    real = plots._save

    def keep(fig: Any, path: Any, svg: bool, *args: Any) -> list[Path]:
        kept.append(fig)
        return real(fig, path, svg, *args)

    monkeypatch.setattr(plots, "_save", keep)
    return kept


def _overlaps(a: Any, b: Any) -> bool:
    return bool(a.x0 < b.x1 and b.x0 < a.x1 and a.y0 < b.y1 and b.y0 < a.y1)


@pytest.mark.slow
@pytest.mark.parametrize("n", [1, 2, 6])
def test_no_legend_covers_its_axes(figures: list[Any], tmp_path: Path, n: int) -> None:
    res = fake_result(n)
    plots.plot_tracking_error(res, tmp_path / "e.png")
    plots.plot_effort(res, tmp_path / "u.png")
    plots.plot_spring_twist(res, tmp_path / "s.png")
    runs = {"linear H∞": res, "nonlinear H∞": fake_result(n, t_final=2.0)}
    plots.plot_comparison(runs, tmp_path / "c.png")
    plots.plot_effort_comparison(runs, tmp_path / "ec.png")
    checked = 0
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    for fig in figures:
        renderer = FigureCanvasAgg(fig).get_renderer()
        fig.draw(renderer)
        for ax in fig.axes:
            legend = ax.get_legend()
            if legend is None:
                continue
            box = legend.get_window_extent(renderer)
            assert not _overlaps(box, ax.get_window_extent(renderer)), (
                f"{fig.texts or ax.get_title()}: the legend covers the axes")
            checked += 1
    assert checked >= 4
