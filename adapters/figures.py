"""Figures of the stages (matplotlib, headless), each written to a given path."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from adapters.tables import write_csv  # noqa: E402
from pasture.grid import FieldGrid  # noqa: E402

if TYPE_CHECKING:  # forecasts run models (torch); the height and synthesis figures never do
    from pasture.forecasting.archive import OriginForecast


#: Axis labels of every map: the grid's x (its first axis) runs east, y north.
MAP_X_LABEL, MAP_Y_LABEL = "x, east (m)", "y, north (m)"


def draw_map(axis: plt.Axes, image: np.ndarray, cell_m: tuple[float, float], **style) -> object:
    """One map in the convention every figure shares: north up (y up the page), x across, both
    in metres from the plot's corner (a (rows = x, cols = y) array, `cell_m` its cell sides)."""
    image = np.asarray(image)
    extent = (0.0, image.shape[0] * cell_m[0], 0.0, image.shape[1] * cell_m[1])
    shown = axis.imshow(image.T, origin="lower", extent=extent, **style)
    axis.set_xlabel(MAP_X_LABEL, fontsize=7)
    axis.set_ylabel(MAP_Y_LABEL, fontsize=7)
    axis.tick_params(labelsize=6)
    return shown


def in_metres(cells: np.ndarray, cell_m: float) -> np.ndarray:
    """Cell indices to the metres of their centres (to mark picks on a map)."""
    return (np.asarray(cells, np.float64) + 0.5) * cell_m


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
    maps: list[np.ndarray], titles: list[str], cell_m: tuple[float, float], path: Path
) -> None:
    """A row of heightmaps with a shared colour scale."""
    low = min(float(m.min()) for m in maps)
    high = max(float(m.max()) for m in maps)
    figure, axes = plt.subplots(1, len(maps), figsize=(4 * len(maps), 3.8), squeeze=False)
    for axis, image, title in zip(axes[0], maps, titles):
        shown = draw_map(axis, image, cell_m, vmin=low, vmax=high, cmap="YlGn")
        axis.set_title(title)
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


class FigureSamples:
    """What the figures need from a stream of forecasts: the maps of one forecast, a pixel
    sample for scatter plots and the field means per lead for box plots."""

    def __init__(self, map_start: int, pixels: int, rng: np.random.Generator) -> None:
        self.map_start, self.pixels, self.rng = map_start, pixels, rng
        self.maps: OriginForecast | None = None
        self.truth: list[np.ndarray] = []
        self.mean: list[np.ndarray] = []
        self.std: list[np.ndarray] = []
        self.field_means: list[np.ndarray] = []
        self.truth_means: list[np.ndarray] = []

    def add(self, forecast: OriginForecast, std: np.ndarray | None, per_forecast: int) -> None:
        if forecast.start == self.map_start:
            self.maps = replace(forecast, std_mm=std)
        chosen = self.rng.integers(0, forecast.truth_mm.size, size=per_forecast)
        self.truth.append(forecast.truth_mm.ravel()[chosen])
        self.mean.append(forecast.mean_mm.ravel()[chosen])
        if std is not None:
            self.std.append(std.ravel()[chosen])
        self.field_means.append(forecast.mean_mm.mean(axis=(1, 2)))
        self.truth_means.append(forecast.truth_mm.mean(axis=(1, 2)))


def lead_maps_figure(samples: dict, leads: list[int], delta: int, cell_m: tuple[float, float],
                     path: Path) -> None:
    """Truth, mean, std and error maps of one test forecast at the chosen lead times; truth and
    every mean of a lead share one colour scale, every error one symmetric scale."""
    names = [name for name, sample in samples.items() if sample.maps is not None]
    columns = [(lead, kind) for lead in leads for kind in ("truth", "mean", "std", "error")]
    figure, axes = plt.subplots(len(names), len(columns),
                                figsize=(2.6 * len(columns), 2.6 * len(names)), squeeze=False)
    def frames(forecast, lead: int) -> dict[str, np.ndarray | None]:
        step = min(lead, forecast.truth_mm.shape[0]) - 1
        return {"truth": forecast.truth_mm[step], "mean": forecast.mean_mm[step],
                "std": None if forecast.std_mm is None else forecast.std_mm[step],
                "error": forecast.mean_mm[step] - forecast.truth_mm[step]}

    scales: dict[tuple[int, str], tuple[float, float]] = {}
    for lead in leads:
        shown_frames = [frames(samples[name].maps, lead) for name in names]
        heights = [f[k] for f in shown_frames for k in ("truth", "mean")]
        scales[lead, "height"] = (min(float(h.min()) for h in heights),
                                  max(float(h.max()) for h in heights))
        spreads = [f["std"] for f in shown_frames if f["std"] is not None]
        if spreads:
            scales[lead, "std"] = (0.0, max(float(s.max()) for s in spreads))
        limit = max(float(np.abs(f["error"]).max()) for f in shown_frames)
        scales[lead, "error"] = (-limit, limit)
    for row, name in enumerate(names):
        forecast = samples[name].maps
        for col, (lead, kind) in enumerate(columns):
            image = frames(forecast, lead)[kind]
            axis = axes[row, col]
            if image is None:
                axis.axis("off")
                continue
            low, high = scales[lead, "height" if kind in ("truth", "mean") else kind]
            shown = draw_map(axis, image, cell_m, vmin=low, vmax=high,
                             cmap="RdBu_r" if kind == "error" else "viridis")
            figure.colorbar(shown, ax=axis, fraction=0.046)
            axis.set_title(f"{name}\n{kind}, lead {lead}" if col == 0 else f"{kind}, lead {lead}",
                           fontsize=8)
    figure.suptitle(f"delta = {delta}: test forecast starting at frame {forecast.start}")
    _save(figure, path)


def predicted_against_true_figure(samples: dict, delta: int, path: Path) -> None:
    """Predicted against true height for sampled pixels, with marginal histograms."""
    names = list(samples)
    figure = plt.figure(figsize=(3.4 * len(names), 3.8))
    grid = figure.add_gridspec(2, len(names), height_ratios=(1, 4), hspace=0.05)
    for col, name in enumerate(names):
        truth = np.concatenate(samples[name].truth)
        mean = np.concatenate(samples[name].mean)
        top = figure.add_subplot(grid[0, col])
        main = figure.add_subplot(grid[1, col], sharex=top)
        limits = (min(truth.min(), mean.min()), max(truth.max(), mean.max()))
        main.hexbin(truth, mean, gridsize=40, mincnt=1, cmap="viridis", bins="log")
        main.plot(limits, limits, color="red", lw=0.8)
        top.hist(truth, bins=50, color="grey", alpha=0.7, label="true")
        top.hist(mean, bins=50, color="tab:blue", alpha=0.5, label="predicted")
        top.set_title(name, fontsize=9)
        top.tick_params(labelbottom=False, labelleft=False)
        main.set(xlabel="true height (mm)", ylabel="predicted (mm)" if col == 0 else None)
    figure.suptitle(f"delta = {delta}: predicted against true (test pixels)")
    figure.savefig(path, dpi=110, format="png", bbox_inches="tight")
    plt.close(figure)


def error_against_spread_figure(samples: dict, delta: int, path: Path) -> None:
    """|error| against predicted std (calibrated): points near the line are honest spread."""
    names = [name for name, sample in samples.items() if sample.std]
    figure, axes = plt.subplots(1, max(len(names), 1), figsize=(4 * max(len(names), 1), 3.6),
                                squeeze=False)
    for col, name in enumerate(names):
        std = np.concatenate(samples[name].std)
        error = np.abs(np.concatenate(samples[name].mean) - np.concatenate(samples[name].truth))
        axis = axes[0, col]
        axis.hexbin(std, error, gridsize=40, mincnt=1, cmap="viridis", bins="log")
        upper = np.quantile(std, 0.995)
        axis.plot([0, upper], [0, 1.645 * upper], color="red", lw=0.8, label="90% bound")
        axis.set(title=name, xlabel="predicted std (mm)", ylabel="|error| (mm)")
        axis.legend(fontsize=8)
    figure.suptitle(f"delta = {delta}: error against predicted spread")
    _save(figure, path)


def lead_boxplot_figure(samples: dict, delta: int, path: Path) -> None:
    """The paper's box plot of field-mean height per lead over the test forecasts (truth beside
    each forecaster), and below it what the boxes hide: each forecaster's error of the field
    mean per lead (its median and the 10-90% range over the forecasts)."""
    names = list(samples)
    truth = np.stack(samples[names[0]].truth_means)
    leads = truth.shape[1]
    figure, (axis, error_axis) = plt.subplots(2, 1, figsize=(max(8, leads * 0.9), 7),
                                              sharex=True, height_ratios=(3, 2))
    width = 0.8 / (len(names) + 1)
    series = [("truth", truth)] + [(name, np.stack(samples[name].field_means)) for name in names]
    for offset, (label, values) in enumerate(series):
        positions = np.arange(1, leads + 1) + (offset - len(series) / 2) * width
        boxes = axis.boxplot(values, positions=positions, widths=width * 0.9, patch_artist=True,
                             showfliers=False, manage_ticks=False)
        colour = plt.cm.tab10(offset)
        for box in boxes["boxes"]:
            box.set_facecolor(colour)
        axis.plot([], [], color=colour, lw=6, label=label)
    for offset, name in enumerate(names, start=1):
        error = np.stack(samples[name].field_means) - np.stack(samples[name].truth_means)
        low, middle, high = np.quantile(error, [0.1, 0.5, 0.9], axis=0)
        positions = np.arange(1, leads + 1)
        error_axis.plot(positions, middle, marker=".", color=plt.cm.tab10(offset), label=name)
        error_axis.fill_between(positions, low, high, color=plt.cm.tab10(offset), alpha=0.12)
    error_axis.axhline(0, color="0.3", lw=0.8)
    error_axis.set_xticks(np.arange(1, leads + 1))
    axis.set(ylabel="field mean height (mm)",
             title=f"delta = {delta}: mean height per lead time (test forecasts)")
    error_axis.set(xlabel="lead (frames)",
                   ylabel="forecast - true field mean (mm)\nmedian, 10-90% range")
    axis.legend(fontsize=7, ncol=3)
    _save(figure, path)


def perception_figures(points: np.ndarray, raw_mm: np.ndarray, processed_mm: np.ndarray,
                       truth_mm: np.ndarray | None, point_heights_mm: np.ndarray, title: str,
                       cell_m: tuple[float, float], folder: Path) -> None:
    """A top view of the cloud coloured by height, raw / processed / true heightmaps, and the
    paper's histogram of raw point heights against processed map values."""
    rng = np.random.default_rng(0)
    sample = points[rng.choice(len(points), size=min(len(points), 300_000), replace=False)]
    figure, axis = plt.subplots(figsize=(6, 5.5))
    shown = axis.scatter(sample[:, 0], sample[:, 1], c=sample[:, 2] * 1000, s=0.2,
                         cmap="viridis", vmin=np.percentile(sample[:, 2] * 1000, 1),
                         vmax=np.percentile(sample[:, 2] * 1000, 99.5))
    figure.colorbar(shown, ax=axis, label="z (mm)")
    axis.set(title=f"point cloud, top view: {title}", xlabel=MAP_X_LABEL, ylabel=MAP_Y_LABEL,
             aspect="equal")
    _save(figure, folder / "top_view.png")
    panels = [("raw", raw_mm), ("processed", processed_mm)]
    if truth_mm is not None:
        panels += [("true field", truth_mm), ("processed - true", processed_mm - truth_mm)]
    heights = [image for label, image in panels if label != "processed - true"]
    low = min(float(np.nanmin(h)) for h in heights)
    high = max(float(np.nanmax(h)) for h in heights)
    figure, axes = plt.subplots(1, len(panels), figsize=(4 * len(panels), 3.6), squeeze=False)
    for axis, (label, image) in zip(axes[0], panels, strict=True):
        error = label == "processed - true"
        limit = float(np.nanmax(np.abs(image))) if error else None
        shown = draw_map(axis, image, cell_m, cmap="RdBu_r" if error else "viridis",
                         vmin=-limit if error else low, vmax=limit if error else high)
        figure.colorbar(shown, ax=axis, fraction=0.046, label="mm")
        axis.set_title(label)
    figure.suptitle(title)
    _save(figure, folder / "heightmaps.png")
    figure, axis = plt.subplots(figsize=(7, 4))
    bins = np.linspace(0, max(np.percentile(point_heights_mm, 99.9), 1.0), 80)
    axis.hist(point_heights_mm, bins=bins, density=True, alpha=0.5, label="raw point heights")
    axis.hist(processed_mm.ravel(), bins=bins, density=True, alpha=0.5, label="processed map")
    if truth_mm is not None:
        axis.hist(truth_mm.ravel(), bins=bins, density=True, alpha=0.5, label="true field")
    axis.set(xlabel="height (mm)", ylabel="density", title=f"raw against processed: {title}")
    axis.legend()
    _save(figure, folder / "histograms.png")


def percentile_tables_figure(percentiles: pd.DataFrame, truth_mean_mm: np.ndarray,
                             growth: pd.DataFrame, path: Path) -> None:
    """The paper's turfgrass tables: point-height percentiles per flight beside the true field
    mean, and growth between flights per percentile beside the true growth (mm)."""
    heights = percentiles.assign(true_mean=truth_mean_mm)
    tables = [("point-height percentiles per flight (mm)", heights)]
    if not growth.empty:
        tables.append(("growth between flights (mm)", growth))
    lines = sum(len(table) + 2 for _, table in tables)
    figure, axes = plt.subplots(len(tables), 1, figsize=(10, 0.25 * lines + 1.0), squeeze=False)
    for axis, (title, table) in zip(axes[:, 0], tables, strict=True):
        axis.axis("off")
        axis.set_title(title, loc="left")
        shown = axis.table(cellText=[[f"{v:.1f}" for v in row] for row in table.to_numpy()],
                           rowLabels=list(table.index), colLabels=list(table.columns),
                           loc="upper center", cellLoc="right")
        shown.auto_set_font_size(False)
        shown.set_fontsize(7)
    _save(figure, path)


def policy_boxplots_figure(table: pd.DataFrame, references: pd.DataFrame, w1: float,
                           path: Path) -> None:
    """The paper's box plots over trials: utility, collected uncertainty, waiting penalty,
    and the forecast error after the deployment (with no deployment and the perfect horizon,
    the ceiling, for reference)."""
    policies = list(dict.fromkeys(table["policy"]))
    panels = [("utility", "utility"), ("uncertainty", "collected uncertainty"),
              ("waiting", "waiting penalty"), ("post_error_mm", "error after deployment (mm)")]
    figure, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 4))
    for axis, (column, title) in zip(axes, panels, strict=True):
        groups = [table.loc[table["policy"] == p, column].to_numpy() for p in policies]
        labels = list(policies)
        if column == "post_error_mm":
            for reference, rows in references.groupby("policy", sort=False):
                groups.append(rows[column].to_numpy())
                labels.append(str(reference))
        axis.boxplot(groups, tick_labels=labels)
        axis.tick_params(axis="x", rotation=35)
        axis.set_title(title)
    figure.suptitle(f"{table['trial'].nunique()} trials, w1 = {w1:g}")
    _save(figure, path)


def deployment_maps_figure(variance: np.ndarray, plans: dict, cell_m: tuple[float, float],
                           path: Path) -> None:
    """Deployments over the predicted variance maps on 9 days of the horizon (3 x 3), one
    colour scale for every day."""
    days = np.unique(np.round(np.linspace(0, len(variance) - 1, 9)).astype(int))
    figure, axes = plt.subplots(3, 3, figsize=(11, 10), squeeze=False)
    markers = {"intermittent": ("x", "white"), "intermittent_submodular": ("o", "cyan"),
               "heuristic": ("+", "red"), "mutual_information": ("^", "lime")}
    low, high = float(np.min(variance[days])), float(np.max(variance[days]))
    for axis, day in zip(axes.ravel(), days, strict=False):
        shown = draw_map(axis, variance[day], cell_m, cmap="magma", vmin=low, vmax=high)
        figure.colorbar(shown, ax=axis, fraction=0.046, label="variance (mm$^2$)")
        for name, plan in plans.items():
            on_day = plan.day == day
            marker, colour = markers.get(name, ("o", "cyan"))
            axis.scatter(in_metres(plan.row[on_day], cell_m[0]),
                         in_metres(plan.col[on_day], cell_m[1]), marker=marker, s=18,
                         label=f"{name} ({int(on_day.sum())})",
                         **({"facecolors": "none", "edgecolors": colour} if marker == "o"
                            else {"c": colour}))
        axis.set_title(f"horizon day {day + 1}")
        axis.legend(loc="upper right", fontsize=6)
    for axis in axes.ravel()[len(days):]:
        axis.axis("off")
    _save(figure, path)


def error_raster_figure(error_maps: dict[str, np.ndarray], intermittent: str,
                        cell_m: tuple[float, float], path: Path) -> None:
    """Per-location RMSE of the forecast after deployment, averaged over trials."""
    panels = [(name, error_maps[name]) for name in ("no_deployment", intermittent,
                                                    "intermittent_submodular", "heuristic")
              if name in error_maps]
    if intermittent in error_maps and "heuristic" in error_maps:
        panels.append(("intermittent - heuristic", error_maps[intermittent]
                       - error_maps["heuristic"]))
    figure, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 3.8), squeeze=False)
    top = max(float(np.max(m)) for n, m in panels if " - " not in n)
    for axis, (name, image) in zip(axes[0], panels, strict=True):
        difference = " - " in name
        limit = float(np.max(np.abs(image))) if difference else top
        shown = draw_map(axis, image, cell_m, cmap="RdBu_r" if difference else "viridis",
                         vmin=-limit if difference else 0, vmax=limit)
        figure.colorbar(shown, ax=axis, fraction=0.046, label="mm")
        axis.set_title(name)
    _save(figure, path)


def budget_curve_figure(means: pd.DataFrame, per_day: int, path: Path) -> None:
    """Error after deployment against the number of deployment days, per policy."""
    figure, axis = plt.subplots(figsize=(6.5, 4.2))
    for policy in means.columns:
        if means[policy].notna().any():
            axis.plot(means.index, means[policy], marker="o", label=policy)
    axis.set(xlabel="deployment days (l)", ylabel="error after deployment (mm)",
             title=f"budget curve, {per_day} picks a day")
    axis.legend()
    _save(figure, path)


def plan_figures(table: pd.DataFrame, curve: pd.DataFrame, trials: list, w1s: list[float],
                 curve_per_day: int, cell_m: tuple[float, float], folder: Path,
                 series: Path) -> None:
    """The plan stage's figures (box plots per w1, deployments of the first trial, the error
    raster, the budget curve) in `folder`, and the budget curve per policy in `series`."""
    folder.mkdir()
    series.mkdir()
    references = table[table["w1"].isna()]
    for w1 in w1s:
        policy_boxplots_figure(table[table["w1"] == w1], references, w1,
                               folder / f"policies_w1_{w1:g}.png")
    first = trials[0]
    first_w1 = f"intermittent@w1={w1s[0]:g}"
    shown = (("intermittent", first_w1), ("intermittent_submodular", "intermittent_submodular"),
             ("heuristic", "heuristic"))
    deployment_maps_figure(first.std_mm ** 2, {name: first.plans[key] for name, key in shown
                                               if key in first.plans},
                           cell_m, folder / "deployments.png")
    error_maps = {name: np.mean([t.error_maps[name] for t in trials], axis=0)
                  for name in first.error_maps}
    error_raster_figure(error_maps, first_w1, cell_m, folder / "error_raster.png")
    means = curve.groupby(["days", "policy"])["post_error_mm"].mean().unstack()
    for policy in means.columns:
        write_csv(series / f"{policy}.csv", {"days": means.index.tolist(),
                                             "post_error_mm": means[policy].tolist()})
    budget_curve_figure(means, curve_per_day, folder / "budget_curve.png")


def synthesis_figures(
    index: pd.DataFrame,
    noisy: np.ndarray,
    example_days: list[str],
    grid: FieldGrid,
    folder: Path,
) -> None:
    """Example maps of the last year on `example_days`, and the map mean against history."""
    site = index["site"].iloc[0]
    frames = index[index["site"] == site]
    last_year = frames[frames["year"] == frames["year"].max()]
    chosen = [
        last_year[last_year["date"].dt.strftime("%m-%d") == day] for day in example_days
    ]
    chosen = [row.iloc[0] for row in chosen if not row.empty]
    if chosen:
        images = [np.asarray(noisy[int(row["frame"])]) for row in chosen]
        titles = [f"{row['date'].date()} (mean {row['mean_mm']:.0f} mm)" for row in chosen]
        example_maps_figure(images, titles, grid.cell_size_m, folder / "example_maps.png")
    else:
        example_maps_figure([np.asarray(noisy[0])], [str(index["date"].iloc[0].date())],
                            grid.cell_size_m, folder / "example_maps.png")
    mean_against_history_figure(index, folder / "mean_vs_history.png")


def gp_figures(table: pd.DataFrame, example, horizon_truth: np.ndarray, steps: list[int],
               error_maps: dict[str, np.ndarray], pair: tuple[str, str],
               cell_m: tuple[float, float], folder: Path, series: Path) -> None:
    """The `gp` stage's figures in `folder`: the paper's truth / DL / GP maps at the given
    forecast steps, the error after deployment per forecaster+placement over trials (box
    plots), the mean per-pixel error of the paper's two pipelines (`pair`), and the example
    trial's plans; one error-per-trial series per combination in `series`."""
    folder.mkdir()
    series.mkdir()
    maps = {"truth": horizon_truth, "DL": example.horizon["dl"][0], "GP": example.horizon["gp"][0]}
    figure, axes = plt.subplots(len(steps), 3, figsize=(11, 3.6 * len(steps)), squeeze=False)
    for row, step in enumerate(steps):
        low = min(float(np.min(m[step - 1])) for m in maps.values())
        high = max(float(np.max(m[step - 1])) for m in maps.values())
        for axis, (name, frames) in zip(axes[row], maps.items(), strict=True):
            shown = draw_map(axis, frames[step - 1], cell_m, cmap="viridis", vmin=low,
                             vmax=high)
            figure.colorbar(shown, ax=axis, fraction=0.046, label="mm")
            axis.set_title(f"step {step}: {name} (mean {np.mean(frames[step - 1]):.1f} mm)")
    _save(figure, folder / "prediction_maps.png")

    combinations = list(dict.fromkeys(table["combination"]))
    figure, axis = plt.subplots(figsize=(max(6.0, 0.9 * len(combinations)), 4.5))
    groups = [table.loc[table["combination"] == c, "post_error_mm"].to_numpy()
              for c in combinations]
    axis.boxplot(groups, tick_labels=combinations)
    axis.tick_params(axis="x", rotation=45)
    axis.set(ylabel="error after deployment (mm)",
             title=f"forecaster + placement, {table['trial'].nunique()} trials")
    _save(figure, folder / "pipeline_errors.png")

    panels = [name for name in pair if name in error_maps]
    figure, axes = plt.subplots(1, len(panels), figsize=(4.4 * len(panels), 3.8), squeeze=False)
    top = max(float(np.max(error_maps[name])) for name in panels)
    for axis, name in zip(axes[0], panels, strict=True):
        shown = draw_map(axis, error_maps[name], cell_m, cmap="viridis", vmin=0, vmax=top)
        figure.colorbar(shown, ax=axis, fraction=0.046, label="mm")
        axis.set_title(f"{name}: mean error per location")
    _save(figure, folder / "error_maps.png")

    gp_variance = example.horizon["gp"][1] ** 2
    shown = {name.split("+", 1)[1]: plan for name, plan in example.plans.items()
             if name.startswith("gp+") and name != "gp+no_deployment"}
    deployment_maps_figure(gp_variance, shown, cell_m, folder / "deployments_gp.png")
    for combination in combinations:
        rows = table[table["combination"] == combination]
        write_csv(series / f"{combination}.csv", {"trial": rows["trial"].tolist(),
                                                  "post_error_mm": rows["post_error_mm"].tolist()})


def season_figure(dates: pd.DatetimeIndex, traces: dict, path: Path) -> None:
    """Each schedule's daily nowcast error and 7-day forecast error over the season, its
    deployment days in a strip of their own below (a fixed schedule: its first phase)."""
    figure, (nowcast, forecast, flights) = plt.subplots(
        3, 1, figsize=(11, 9), sharex=True, height_ratios=(3, 3, 0.25 * len(traces) + 0.5))
    for k, (name, trace) in enumerate(traces.items()):
        line, = nowcast.plot(dates, trace.nowcast_rmse_mm[0], lw=1.2, label=name)
        forecast.plot(dates, trace.forecast_rmse_mm[0], lw=1.2, color=line.get_color())
        flights.eventplot([dates[trace.flown[0] > 0]], lineoffsets=k, linelengths=0.7,
                          colors=[line.get_color()])
    nowcast.set_ylabel("nowcast RMSE (mm)")
    nowcast.set_title("Closed-loop season: daily nowcast and 7-day forecast error, and the "
                      "days each schedule flew")
    nowcast.legend(ncol=min(4, len(traces)), fontsize=8)
    forecast.set_ylabel("7-day forecast RMSE (mm)")
    flights.set_yticks(range(len(traces)), list(traces), fontsize=7)
    flights.set_ylim(-0.6, len(traces) - 0.4)
    flights.invert_yaxis()
    flights.set_xlabel("date (ticks: deployment days)")
    _save(figure, path)
