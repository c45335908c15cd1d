"""Stage `report`: what the pipeline found, in one place a researcher opens first.

Reads the metrics and series of the stages that answer the paper's questions and writes
`reports/findings.md` and the self-contained `reports/findings.html`: the findings in plain
words (each with the metric it rests on, its interval and n, and a verdict read off a paired
interval: `pasture.reporting.findings`), the paper's tables II-IV with ours beside them, the
paper's figures with ours, the charts that compare (also `plots/compare/`, what `dvc plots
show` draws) and how the run was made. Nothing in it depends on the clock or the commit, so a
rerun on the same inputs writes the same bytes.
"""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd

from adapters import catalog
from adapters.params import Params
from adapters.profiles import is_applied
from adapters.report import (
    Block,
    Bullets,
    Figure,
    Heading,
    Paragraph,
    Table,
    html_page,
    markdown,
    series_chart,
)
from adapters.stage import run
from adapters.tables import staged_outputs
from adapters.tracking import StageRun, dvc_md5
from pasture.reporting.findings import (
    VERDICTS,
    Finding,
    interval_of_mean,
    forecast_findings,
    gp_findings,
    growth_findings,
    perception_findings,
    planning_findings,
    season_findings,
)
from pasture.reporting.series import distinct_means, long_series, mean_with_interval

TITLE = "What the pipeline found"
#: The paper's Table II (mm): RMSE, MAE, MPAE, ASTD on its GMM data, by (stride, with UE).
PAPER_TABLE_II = {(4, True): ("19.25", "13.42", "11.91", "9.27"),
                  (1, True): ("6.91", "5.12", "4.65", "8.31"),
                  (4, False): ("24.65", "18.79", "15.62", "--"),
                  (1, False): ("18.52", "14.38", "13.13", "--")}
#: Its point-cloud columns (stride 4 only).
PAPER_TABLE_II_CLOUD = {True: ("7.41", "6.46", "3.672", "12.39"),
                        False: ("19.31", "18.07", "10.58", "--")}
#: Our figure for each of the paper's figures that the pipeline reproduces: the stage's figure
#: folder and the file in it (`{last}`: the longest stride).
PAPER_FIGURES = (
    ("Fig. 5", catalog.HEIGHT_FIGURES, "history.png", "the historical average height by day of year"),
    ("Figs. 7-8", catalog.PERCEPTION_FIGURES, "top_view.png", "a simulated flight's point cloud"),
    ("Fig. 9", catalog.PERCEPTION_FIGURES, "heightmaps.png", "raw and processed heightmaps of a flight"),
    ("Fig. 10", catalog.PERCEPTION_FIGURES, "histograms.png", "their height histograms"),
    ("Tables V-VI", catalog.PERCEPTION_FIGURES, "percentile_tables.png",
     "height percentiles of the flights and the growth they imply"),
    ("Fig. 11", catalog.EVALUATE_FIGURES, "mean_by_lead_delta{last}.png",
     "mean height by lead, truth against forecasts (the longest stride)"),
    ("Fig. 12", catalog.EVALUATE_FIGURES, "maps_delta{last}.png",
     "truth, forecast mean, spread and error maps (the longest stride)"),
    ("Fig. 13", catalog.EVALUATE_FIGURES, "predicted_true_delta{last}.png", "forecast against truth"),
    ("Figs. 14-15", catalog.EVALUATE_FIGURES, "error_spread_delta{last}.png", "error against spread"),
    ("Figs. 16-17", catalog.PLAN_FIGURES, "policies_w1_5.png",
     "utility, collected uncertainty and waiting penalty per policy (w1 = 5)"),
    ("Figs. 18-19", catalog.PLAN_FIGURES, "policies_w1_10.png", "the same with w1 = 10"),
    ("Fig. 20", catalog.PLAN_FIGURES, "deployments.png", "each policy's deployments over the variance"),
    ("Fig. 21", catalog.PLAN_FIGURES, "error_raster.png", "the error after deployment, per location"),
    ("Fig. 22", catalog.GP_FIGURES, "prediction_maps.png", "truth, DL and GP forecasts"),
    ("Figs. 23-24", catalog.GP_FIGURES, "error_maps.png", "the error after deployment of each pipeline"),
)


def read_json(path: Path) -> dict:
    return json.loads(path.read_text())


def read_series(folder: Path, pattern: str, strip: str = "") -> dict[str, pd.DataFrame]:
    return {p.stem.removeprefix(strip): pd.read_csv(p) for p in sorted(folder.glob(pattern))}


def comparison_series(params: Params, evaluate: dict, trials: pd.DataFrame,
                      curve: pd.DataFrame, gp_trials: pd.DataFrame) -> dict[str, pd.DataFrame]:
    """The data of each chart that compares, by file name (without `.csv`)."""
    series: dict[str, pd.DataFrame] = {}
    for delta in params.sequences.deltas:
        scores = evaluate[f"delta_{delta}"]
        names = distinct_means([n for n, e in scores.items()
                                if isinstance(e, dict) and "by_lead" in e])
        series[f"rmse_by_lead/delta{delta}"] = long_series(
            {n: pd.DataFrame({"lead": range(1, len(scores[n]["by_lead"]["rmse"]) + 1),
                              "rmse_mm": scores[n]["by_lead"]["rmse"]}) for n in names},
            "lead", "rmse_mm")
        series[f"reliability/delta{delta}"] = long_series(
            read_series(catalog.EVALUATE_RELIABILITY, f"delta{delta}-*.csv", f"delta{delta}-"),
            "nominal", "observed")
    series["validation_loss"] = long_series(
        {f"{m}-delta{d}": pd.read_csv(catalog.TRAIN_SERIES(model=m, delta=d))
         for m in params.train.models for d in params.sequences.deltas},
        "epoch", "validation_loss")
    series["budget_curve"] = mean_with_interval(curve, "policy", "days", "post_error_mm")
    first_w1 = params.plan.paper.w1[0]
    chosen = trials[(trials["w1"] == first_w1) | trials["w1"].isna()]
    series["plan_trials"] = chosen[["trial", "post_error_mm", "policy"]].rename(
        columns={"policy": "series"}).sort_values(["series", "trial"], ignore_index=True)
    series["gp_trials"] = gp_trials[["trial", "post_error_mm", "combination"]].rename(
        columns={"combination": "series"}).sort_values(["series", "trial"], ignore_index=True)
    series["season_nowcast"] = long_series(
        read_series(catalog.SEASON_SERIES, "*.csv"), "date", "nowcast_rmse_mm")
    return series


#: How each comparison chart is drawn in the report: title, axes and style.
CHARTS = {
    "rmse_by_lead": ("Test RMSE by lead time, every forecaster (stride {d})", "lead",
                           "rmse_mm", "lead (steps of the stride)", "RMSE (mm)", {}),
    "reliability": ("Reliability: observed against nominal coverage of the central "
                          "interval (stride {d})", "nominal", "observed", "nominal coverage",
                          "observed coverage", {"diagonal": True}),
    "validation_loss": ("Validation loss per epoch, every model", "epoch", "validation_loss",
                        "epoch", "validation loss (normalised MSE)", {}),
    "budget_curve": ("Error after deployment by the days flown (mean and 95% interval over "
                     "instances)", "days", "post_error_mm", "deployment days",
                     "error after deployment (mm)", {"band": True}),
    "plan_trials": ("Error after deployment, each trial (w1 = {w1:g})", "trial", "post_error_mm",
                    "trial", "error after deployment (mm)", {"points": True}),
    "gp_trials": ("Error after deployment, each trial: DL and GP pipelines", "trial",
                  "post_error_mm", "trial", "error after deployment (mm)", {"points": True}),
    "season_nowcast": ("Nowcast error through the first test season, every schedule", "date",
                       "nowcast_rmse_mm", "date", "nowcast RMSE (mm)", {"time_axis": True}),
}


def chart_spec(name: str) -> tuple:
    """How chart `name` (`question` or `question/delta<d>`) is drawn."""
    return CHARTS[name.split("/")[0]]


def table_ii(params: Params, evaluate: dict, perception: dict) -> list[Block]:
    """The paper's Table II with every trained model's figures beside it."""
    rows = []
    for (delta, ue), paper in PAPER_TABLE_II.items():
        if f"delta_{delta}" not in evaluate:
            continue
        scores = evaluate[f"delta_{delta}"]
        rows.append((f"delta {delta}{' + UE' if ue else ''}", "paper", *paper, ""))
        for model in params.train.models:
            entry = scores[model if ue else f"{model}_no_ue"]
            years = entry["rmse_by_year"].values()
            rows.append(("", model, f"{entry['rmse']:.2f}", f"{entry['mae']:.2f}",
                         f"{entry['mape']:.2f}",
                         f"{entry['astd']:.2f}" if "astd" in entry else "--",
                         f"{scores['n_forecasts']} ({min(years):.1f}-{max(years):.1f})"))
    blocks: list[Block] = [
        Heading("Table II: forecast accuracy (mm)", 3),
        Paragraph("RMSE, MAE, MAPE (the paper's MPAE, %) and ASTD of every trained model on "
                  "the test years, with and without MC-dropout uncertainty (UE), beside the "
                  "paper's. The last column: the forecasts scored and the range of the RMSE "
                  "over the test years. The 90% bootstrap range of the best model's RMSE is "
                  "in the findings above."),
        Table(("setting", "source", "RMSE", "MAE", "MAPE", "ASTD",
               "n forecasts (RMSE by year)"), tuple(rows))]
    cloud = perception.get("prediction", {}).get("delta_4")
    if cloud:
        cloud_rows = [("delta 4 + UE", "paper", *PAPER_TABLE_II_CLOUD[True])]
        cloud_rows += [("", model, f"{cloud[model]['point_cloud']['rmse_mm']:.2f}",
                        f"{cloud[model]['point_cloud']['mae_mm']:.2f}",
                        f"{cloud[model]['point_cloud']['mape_pct']:.2f}",
                        f"{cloud[model]['point_cloud']['astd_mm']:.2f}")
                       for model in params.train.models if model in cloud]
        blocks += [Paragraph(f"Point-cloud columns: the forecast made from the perceived "
                             f"flights' heightmaps, one origin ({cloud['origin']}), n = 1."),
                   Table(("setting", "source", "RMSE", "MAE", "MAPE", "ASTD"),
                         tuple(cloud_rows))]
    return blocks


def mean_range(mean: float, std: float, n: int) -> str:
    low, high = interval_of_mean(mean, std, n)
    return f"{low:.2f} to {high:.2f}"


def tables_iii_iv(params: Params, gp: dict) -> list[Block]:
    dl, gp_name = params.plan.model, f"gp_{params.gp.comparison.kernel}"
    paper = gp["paper_reference"]
    rows = []
    for step, forecasts in sorted(gp["prediction"].items(), key=lambda i: int(i[0][6:])):
        ours_dl, ours_gp = forecasts[dl], forecasts[gp_name]
        rows.append((step[6:], "ours", f"{ours_dl['truth_mean']:.2f}",
                     f"{ours_dl['prediction_mean']:.2f}",
                     f"{abs(ours_dl['prediction_mean'] - ours_dl['truth_mean']):.2f}",
                     f"{ours_gp['prediction_mean']:.2f}",
                     f"{abs(ours_gp['prediction_mean'] - ours_gp['truth_mean']):.2f}"))
        if step in paper["prediction"]:
            p = paper["prediction"][step]
            rows.append((step[6:], "paper", f"{p['truth']:.2f}", f"{p['dl']:.2f}",
                         f"{p['dl_error']:.2f}", f"{p['gp']:.2f}", f"{p['gp_error']:.2f}"))
    pipelines = [("DL pipeline (dl+intermittent)", gp["pipeline"]["dl+intermittent"],
                  paper["pipeline"]["dl"]),
                 ("GP pipeline (gp+mutual_information)",
                  gp["pipeline"]["gp+mutual_information"], paper["pipeline"]["gp"])]
    return [
        Heading("Table III: mean height forecast, DL against GP (mm)", 3),
        Paragraph(f"At forecast steps 5 and 15 (stride {params.plan.delta}; DL = {dl}, GP = "
                  f"{gp_name}): mean truth, mean forecast and the paper's error (their "
                  "difference)."),
        Table(("step", "source", "truth", "DL", "DL error", "GP", "GP error"), tuple(rows)),
        Heading("Table IV: error after deployment, DL pipeline against GP pipeline (mm)", 3),
        Paragraph("Ours: the mean over the trials, its std and the 90% interval of the mean; "
                  "the paper's over its 50 trials."),
        Table(("pipeline", "ours mean", "ours std", "90% interval", "n trials", "paper mean",
               "paper std"),
              tuple((name, f"{o['post_error_mm_mean']:.2f}", f"{o['post_error_mm_std']:.2f}",
                     mean_range(o["post_error_mm_mean"], o["post_error_mm_std"], gp["trials"]),
                     str(gp["trials"]), f"{p['post_error_mm_mean']:.2f}",
                     f"{p['post_error_mm_std']:.2f}") for name, o, p in pipelines)),
    ]


def policy_table(params: Params, plan: dict) -> list[Block]:
    """The numbers behind the paper's Figs. 16-19 and 21, per waiting weight."""
    rows = []
    for w1 in params.plan.paper.w1:
        summary = plan[f"w1_{w1:g}"]
        for policy in [*params.plan.policies, "no_deployment", "perfect_horizon"]:
            entry = summary.get(policy)
            if entry is None:
                continue
            utility = (f"{entry['utility_mean']:.4g} +- {entry['utility_std']:.3g}"
                       if "utility_mean" in entry else "--")
            rows.append((f"{w1:g}", policy, utility, f"{entry['post_error_mm_mean']:.2f} +- "
                         f"{entry['post_error_mm_std']:.2f}",
                         mean_range(entry["post_error_mm_mean"], entry["post_error_mm_std"],
                                    plan["trials"]), str(plan["trials"])))
    return [Heading("Deployment policies (Figs. 16-19, 21)", 3),
            Paragraph("Utility (the paper's objective; higher is better) and the forecast "
                      "error after deployment (mean +- std over the trials, and the 90% "
                      "interval of its mean). The paper's figures show the same quantities as "
                      "box plots over its 50 trials."),
            Table(("w1", "policy", "utility", "error after deployment (mm)", "90% interval",
                   "n trials"),
                  tuple(rows))]


def paper_figures(params: Params) -> list[Block]:
    """Our figure for each of the paper's; one a stage did not draw this run is named."""
    paths = [(label, folder / name.format(last=max(params.sequences.deltas)), caption)
             for label, folder, name, caption in PAPER_FIGURES]
    missing = [f"{label} (`{path}`)" for label, path, _ in paths if not path.exists()]
    return [Heading("The paper's figures, reproduced"),
            *(Figure(path, f"{label} of the paper: {caption}")
              for label, path, caption in paths if path.exists()),
            *([Paragraph("Not drawn by this run: " + ", ".join(missing) + ".")]
              if missing else [])]


def finding_blocks(findings: list[Finding]) -> list[Block]:
    counts = {verdict: sum(f.verdict == verdict for f in findings) for verdict in VERDICTS}
    blocks: list[Block] = [
        Heading("Findings"),
        Paragraph("Each claim, what our run says, and the figure it rests on. A comparison's "
                  "verdict comes from its paired 95% interval: one that includes 0 is marked "
                  "**too few trials to separate**, whatever the means say. Tally: "
                  + ", ".join(f"{n} {verdict}" for verdict, n in counts.items()) + ".")]
    for finding in findings:
        blocks.append(Paragraph(f"**{finding.claim}** Verdict: **{finding.verdict}**. "
                                f"{finding.ours}"))
        blocks.append(Bullets(tuple(e.text() for e in finding.evidence)))
    return blocks


def how_it_ran(params: Params, inputs: list[Path]) -> list[Block]:
    name = ("paper (profiles/paper.yaml applied)" if is_applied(catalog.PAPER_PROFILE, params)
            else "default (params.yaml; `make run-paper` runs profiles/paper.yaml)")
    return [
        Heading("How this was run"),
        Bullets((f"Params profile: {name}.",
                 f"Sizes: {params.plan.trials} plan trials, {params.gp.comparison.trials} GP "
                 f"comparison trials, {params.height.split.test_years} test years, strides "
                 f"{', '.join(map(str, params.sequences.deltas))}, models "
                 f"{', '.join(params.train.models)}.",
                 "Code: the commit whose `dvc.lock` records these outputs "
                 "(`git log -1 -- dvc.lock`); the MLflow run of this stage carries the commit "
                 "it ran (tag `git_commit`).",
                 *(f"`{path}`: md5 {dvc_md5(path)} (as `dvc.lock` records it)"
                   for path in inputs))),
    ]


def main(params: Params, tracked: StageRun) -> None:
    evaluate = read_json(catalog.EVALUATE_METRICS)
    plan, gp = read_json(catalog.PLAN_METRICS), read_json(catalog.GP_METRICS)
    season, perception = read_json(catalog.SEASON_METRICS), read_json(catalog.PERCEPTION_METRICS)
    validation = read_json(catalog.VALIDATION_METRICS)
    trials = pd.read_parquet(catalog.PLAN / "trials.parquet")
    curve = pd.read_parquet(catalog.PLAN / "budget_curve.parquet")
    gp_trials = pd.read_parquet(catalog.GP_COMPARISON / "trials.parquet")
    first_w1 = params.plan.paper.w1[0]
    gp_name = f"gp_{params.gp.comparison.kernel}"
    findings = [
        *forecast_findings(evaluate), *perception_findings(perception),
        *planning_findings(plan, trials, first_w1),
        *gp_findings(gp, params.plan.model, gp_name,
                     int(evaluate[f"delta_{params.plan.delta}"][gp_name]["n_forecasts"])),
        *season_findings(season), *growth_findings(validation)]
    series = comparison_series(params, evaluate, trials, curve, gp_trials)
    inputs = [catalog.EVALUATE_METRICS, catalog.PLAN_METRICS, catalog.GP_METRICS,
              catalog.SEASON_METRICS, catalog.PERCEPTION_METRICS, catalog.VALIDATION_METRICS,
              catalog.PLAN, catalog.GP_COMPARISON]
    with staged_outputs() as outputs:
        compare, figures = outputs.path(catalog.COMPARE_SERIES), outputs.path(
            catalog.REPORT_FIGURES)
        compare.mkdir()
        figures.mkdir()
        charts: list[Block] = [Heading("Charts that compare")]
        for name, frame in series.items():
            (compare / name).parent.mkdir(exist_ok=True)
            frame.to_csv(compare / f"{name}.csv", index=False, float_format="%.6g")
            title, x, y, x_label, y_label, style = chart_spec(name)
            title = title.format(d=name.removeprefix(name.rstrip("0123456789")), w1=first_w1)
            image = name.replace("/", "_") + ".png"
            series_chart(frame, x, y, figures / image, title=title, x_label=x_label,
                         y_label=y_label, **style)
            charts.append(Figure(catalog.REPORT_FIGURES / image, title))
        blocks: list[Block] = [
            Heading(TITLE, 1),
            Paragraph("The pipeline's answers to the paper's questions, from this run's "
                      "metrics: the findings first, then the paper's tables and figures with "
                      "ours, then the charts that compare. Regenerated by `dvc repro` "
                      "(stage `report`)."),
            *finding_blocks(findings),
            Heading("The paper's tables, reproduced"),
            *table_ii(params, evaluate, perception), *tables_iii_iv(params, gp),
            *policy_table(params, plan),
            *paper_figures(params),
            *charts, *how_it_ran(params, inputs)]
        # the HTML embeds the report's own charts from where they are being written
        resolved = [Figure(figures / block.path.relative_to(catalog.REPORT_FIGURES),
                           block.caption)
                    if isinstance(block, Figure) and block.path.is_relative_to(
                        catalog.REPORT_FIGURES) else block for block in blocks]
        outputs.path(catalog.REPORT_HTML).write_text(html_page(resolved, TITLE))
        outputs.path(catalog.REPORT_MARKDOWN).write_text(
            markdown(blocks, catalog.REPORT_MARKDOWN.parent))
    tracked.log_artifacts([catalog.REPORT_MARKDOWN, catalog.REPORT_HTML], "report")
    held = sum(f.verdict == "holds" for f in findings)
    print(f"report: {len(findings)} findings ({held} hold), {len(series)} comparison charts; "
          f"{catalog.REPORT_HTML}")


if __name__ == "__main__":
    run(main, tracked="report")
