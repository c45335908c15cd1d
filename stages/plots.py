"""Figures of the stages (matplotlib, headless), each written to a given path."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402


def _save(figure: plt.Figure, path: Path) -> None:
    figure.tight_layout()
    figure.savefig(path, dpi=110, format="png")
    plt.close(figure)


def height_history_figure(history: pd.DataFrame, stats: pd.DataFrame, path: Path) -> None:
    """The paper's "historical data" figure: one line per year; mean +- std by day of year."""
    sites = list(stats["site"].unique())
    figure, axes = plt.subplots(len(sites), 2, figsize=(12, 4 * len(sites)), squeeze=False)
    for row, site in enumerate(sites):
        years = history[history["site"] == site]
        colours = plt.cm.viridis(np.linspace(0, 1, years["year"].nunique()))
        for colour, (year, frame) in zip(colours, years.groupby("year")):
            axes[row, 0].plot(frame["doy"], frame["height_mm"], color=colour, lw=0.7, label=year)
        axes[row, 0].set(title=f"{site}: average height per year", xlabel="day of year",
                         ylabel="height (mm)")
        site_stats = stats[stats["site"] == site]
        axes[row, 1].fill_between(
            site_stats["doy"], site_stats["mean_mm"] - site_stats["std_mm"],
            site_stats["mean_mm"] + site_stats["std_mm"], alpha=0.3, label="mean +- std",
        )
        axes[row, 1].plot(site_stats["doy"], site_stats["mean_mm"], lw=1.5, label="mean")
        axes[row, 1].set(title=f"{site}: mean and std over years", xlabel="day of year",
                         ylabel="height (mm)")
        axes[row, 1].legend()
    _save(figure, path)


def example_maps_figure(
    maps: list[np.ndarray], titles: list[str], extent: tuple[float, float], path: Path
) -> None:
    """A row of heightmaps with a shared colour scale (x down the rows, y across)."""
    low = min(float(m.min()) for m in maps)
    high = max(float(m.max()) for m in maps)
    figure, axes = plt.subplots(1, len(maps), figsize=(4 * len(maps), 3.8), squeeze=False)
    for axis, image, title in zip(axes[0], maps, titles):
        shown = axis.imshow(image, origin="lower", vmin=low, vmax=high, cmap="YlGn",
                            extent=(0, extent[1], 0, extent[0]))
        axis.set(title=title, xlabel="y (m)", ylabel="x (m)")
    figure.colorbar(shown, ax=axes[0].tolist(), label="height (mm)", shrink=0.85)
    figure.savefig(path, dpi=110, format="png")
    plt.close(figure)


def mean_against_history_figure(index: pd.DataFrame, path: Path) -> None:
    """The synthesized map mean per day against the historical height it must match."""
    figure, axes = plt.subplots(2, 1, figsize=(12, 6), sharex=True)
    for site, frame in index.groupby("site"):
        axes[0].plot(frame["date"], frame["history_mm"], lw=1.0, label=f"{site} history")
        axes[0].plot(frame["date"], frame["mean_mm"], lw=0.6, ls="--", label=f"{site} map mean")
        axes[1].plot(frame["date"], frame["mean_mm"] - frame["history_mm"], lw=0.6, label=site)
    axes[0].set(ylabel="height (mm)", title="map mean against history")
    axes[1].set(ylabel="map mean - history (mm)", xlabel="date")
    axes[0].legend(fontsize=8)
    _save(figure, path)
