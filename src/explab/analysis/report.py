"""A study's results page: its table beside the paper's, the steps to a 100 % success ratio
and the speed-ups, and its figures, from the runs a sweep wrote (their success ratios:
:mod:`explab.analysis.success`). A study with ``metric="return"`` gets
:mod:`explab.analysis.return_report`'s page instead.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure as MplFigure

from explab.analysis import heatmaps, plots
from explab.analysis.diagnostics import study_section
from explab.analysis.pages import (
    finish_page,
    provenance,
    report_command,
    run_sources,
    time_per_seed,
)
from explab.analysis.return_report import write_return_report
from explab.analysis.success import CellResult, collect, steps_to_full_success
from explab.study.model import Group, Study


def _pct(mean: float, std: float | None = None) -> str:
    if not math.isfinite(mean):
        return "–"
    text = f"{100 * mean:.0f} %"
    if std is not None and math.isfinite(std) and round(100 * std) > 0:
        text += f" ± {100 * std:.0f}"
    return text


def _steps(n: float | None) -> str:
    if n is None or not math.isfinite(n):
        return "not reached"
    if n >= 1e6:
        return f"{n / 1e6:.2f}M"
    return f"{n / 1e3:.0f}k" if n >= 1e4 else f"{n:,.0f}"


def _time_per_seed(res: CellResult, budget: int) -> str:
    return time_per_seed([(s, c.wall_s, _steps(c.last_step), c.under_way(budget))
                          for s, c in zip(res.seeds, res.curves)])


def _mean_steps_to(res: CellResult, budget: int) -> tuple[float | None, int]:
    """Mean steps to 100 % over the seeds that got there within the budget, and their count."""
    hits = [s for s in (steps_to_full_success(c) for c in res.curves) if s is not None and s <= budget]
    return (float(np.mean(hits)) if hits else None), len(hits)


def plot_study_figure(study: Study, results: dict[str, CellResult], fig_key: str, out: Path,
                      budget: int, window: int = 100) -> Path | None:
    spec = next(f for f in study.figures if f.key == fig_key)
    groups = [g for g in spec.groups if any(f"{g}/{m}" in results for m in spec.methods)]
    if not groups:
        return None
    fig = MplFigure(figsize=(4.6 * len(groups), 3.8))
    FigureCanvasAgg(fig)
    for i, gkey in enumerate(groups):
        ax = fig.add_subplot(1, len(groups), i + 1)
        for mkey in spec.methods:
            res = results.get(f"{gkey}/{mkey}")
            if res is None:
                continue
            hi = min(min(c.last_step for c in res.curves), budget)
            # from the 20th episode on: the first few alone swing between 0 and 1
            kept = [(c.steps[ok], c.ratio[ok]) for c in res.curves
                    if (ok := np.isfinite(c.ratio) & (c.episodes >= min(20, window))).any()]
            if not kept:
                continue
            grid = plots.curve_grid([s for s, _ in kept], 0, hi)
            arr = np.stack([np.interp(grid, s, r, left=0.0) for s, r in kept])
            mean, std = arr.mean(0), arr.std(0)
            label = f"{study.method(mkey).label} ({len(kept)})"
            (line,) = ax.plot(grid, mean, label=label, marker=plots.curve_marker(len(grid)))
            if len(kept) > 1:
                ax.fill_between(grid, mean - std, mean + std, color=line.get_color(), alpha=0.2, linewidth=0)
        plots.ratio_panel(ax, study.group(gkey).label, f"success ratio (last {window} episodes)" if i == 0 else None)
    return plots.save_figure(fig, out, spec.title)


def cell_budget(study: Study, group: Group, name: str | int, scale: float, res: CellResult | None) -> int:
    """The step a cell is read at: its group's budget (the dense maze's 2M where the others
    have 10M), or further where every seed of it was extended past that, up to the study's
    budget (issue 47: dense runs go on to 10M where 2M did not hold 100 %)."""
    full = study.budget(name, None, scale)
    own = study.budget(name, group, scale)
    if res is None or not res.curves or own >= full:
        return own
    return max(own, min(full, res.reached))


@dataclass
class _Page:
    """What every section of a success study's page reads."""

    study: Study
    results: dict[str, CellResult]
    budget: int  # the steps the table is read at
    at: dict[str, int]  # each cell's own reading step (a group of its own budget)
    window: int
    out: Path
    img_dir: Path

    def step(self, key: str) -> int:
        return self.at.get(key, self.budget)


def write_report(study: Study, root: str | Path = "runs/studies", out: str | Path | None = None,
                 budget: str | int | None = None, window: int = 100, budget_scale: float = 1.0,
                 archive: str | Path | None = None) -> Path:
    """Write ``out`` (markdown) and its figures beside it, in ``img/``; the table is read at
    ``budget`` (a number of steps or a budget's name, times ``budget_scale``), from the runs
    under ``root`` and, where it has more of them, ``archive``."""
    if study.metric == "return":
        return write_return_report(study, root, out, budget or "reduced", budget_scale, archive)
    command = report_command(study, budget or "reduced", budget_scale, root, archive, out, window)
    name = budget or "reduced"
    steps = study.budget(name, None, budget_scale)
    out = Path(out) if out is not None else Path(root) / study.name / "report.md"
    results = collect(study, root, window, archive)
    at = {f"{g.key}/{m}": cell_budget(study, g, name, budget_scale, results.get(f"{g.key}/{m}"))
          for g in study.groups for m in study.method_keys()}
    page = _Page(study, results, steps, at, window, out, out.parent / "img" / study.name)
    lines = _header(page, provenance(command), run_sources(results, root, archive))
    lines += _success_table(page)
    lines += _exploration(page)
    steps_lines, to_full = _steps_to_full(page)
    lines += steps_lines
    lines += _speedups(page, to_full)
    lines += _figures(page)
    lines += _first_visits(page)
    lines += study_section(study, results, steps, page.img_dir, out.parent)
    lines += _runs(page)
    return finish_page(out, lines, study, "Published numbers", [
        f"explab sweep {study.name} --budget reduced        # this machine, resumable",
        f"explab sweep {study.name} --budget full --ray auto # the paper's budget, on a Ray cluster",
        f"explab report {study.name} --budget {steps}"])


def _header(page: _Page, provenance_text: str, sources: str) -> list[str]:
    return [f"# {page.study.title}", "",
            (f"From {page.study.paper}. {provenance_text} on "
             f"{time.strftime('%Y-%m-%d')} from "
             f"{sources}, "
             f"read at {_steps(page.budget)} steps (`--budget`). The success ratio is that of the "
             f"last {page.window} training episodes (sampled actions, as the papers measure it "
             "during training); mean ± std over seeds, the number of seeds in brackets."), ""]


def _success_table(page: _Page) -> list[str]:
    """The table beside the paper's: the grid's methods, then an ablation's where it has a
    result (its other cells: "–")."""
    study, results, budget = page.study, page.results, page.budget
    cells = {(c.group.key, c.method.key) for c in study.cells(seeds=[study.seeds[0]])}
    methods = [m.key for m in study.methods] + [
        k for k in study.method_keys() if k not in {m.key for m in study.methods}
        and any(f"{g.key}/{k}" in results for g in study.groups)]
    head = "| method | " + " | ".join(f"{g.label}: ours | paper" for g in study.groups) + " |"
    lines = [(f"## Success ratio at {_steps(budget)} steps (the paper: at "
              f"{_steps(study.paper_steps or study.budgets['full'])})"), "", head,
             "|---|" + "---:|---:|" * len(study.groups)]
    for mkey in methods:
        row = [study.method(mkey).label]
        for g in study.groups:
            ours = "not run" if (g.key, mkey) in cells else "–"
            res = results.get(f"{g.key}/{mkey}")
            if res is not None:
                ours = _success_cell(res, page.step(f"{g.key}/{mkey}"), budget)
            paper = study.anchors.get((g.key, mkey))
            row += [ours, _pct(paper) if paper is not None else "–"]
        lines.append("| " + " | ".join(row) + " |")
    if any("‡" in line for line in lines):
        lines += ["", f"‡: fewer than {page.window} episodes had ended in some seed by then."]
    return lines + [""]


def _success_cell(res: CellResult, b: int, budget: int) -> str:
    """One cell of the table, read at ``b``: a sweep under way is read from its finished
    seeds, the rest named."""
    done, going = res.split(b)
    if done and going:
        res = CellResult(done, [])
    mean, std = res.at(b)
    ours = f"{_pct(mean, std)} ({len(res.curves)})"
    if not res.window_full(b):
        ours += " ‡"
    if done and going:
        ours += (f", {len(going)} more under way (at "
                 f"{_steps(min(c.last_step for c in going))})")
    elif not all(c.covers(b) for c in res.curves):
        ours += f", at {_steps(res.reached)}"
    if b != budget:  # a group of its own budget (the dense maze's 2M)
        ours += f", at {_steps(b)}"
    return ours


def _exploration(page: _Page) -> list[str]:
    study = page.study
    covered = {k: r.coverage_at(page.step(k)) for k, r in page.results.items()}
    if not any(math.isfinite(m) for m, _ in covered.values()):
        return []
    lines = [f"## Exploration: share of the map visited by {_steps(page.budget)} steps", "",
             ("The exploration probe's reachable cells that training had visited (all "
              "envs, all episodes); mean ± std over the seeds that reached the budget."), "",
             "| method | " + " | ".join(g.label for g in study.groups) + " |",
             "|---|" + "---:|" * len(study.groups)]
    for mkey in study.method_keys():
        cells = [covered.get(f"{g.key}/{mkey}") for g in study.groups]
        if all(c is None for c in cells):
            continue
        lines.append(f"| {study.method(mkey).label} | " + " | ".join(
            "–" if c is None else _pct(*c) for c in cells) + " |")
    return lines + [""]


def _steps_to_full(page: _Page) -> tuple[list[str], dict[str, float | None]]:
    """The steps-to-100 % table, and each cell's mean steps for the speed-ups."""
    study = page.study
    lines = ["## Steps to a 100 % success ratio", "",
             (f"The first step at which {page.window} training episodes in a row were successes; the "
              "mean over the seeds that got there within the budget (how many, of how many; a "
              "seed short of the budget that has not got there yet is counted as under way)."), "",
             "| method | " + " | ".join(g.label for g in study.groups) + " |",
             "|---|" + "---:|" * len(study.groups)]
    to_full: dict[str, float | None] = {}
    for mkey in study.method_keys():
        row = [study.method(mkey).label]
        any_cell = False
        for g in study.groups:
            res = page.results.get(f"{g.key}/{mkey}")
            if res is None:
                row.append("–")
                continue
            any_cell = True
            b = page.step(f"{g.key}/{mkey}")
            mean, hits = _mean_steps_to(res, b)
            to_full[f"{g.key}/{mkey}"] = mean
            # a short seed that has not got there has not failed yet: counted apart
            going = sum(steps_to_full_success(c) is None for c in res.split(b)[1])
            row.append(f"{_steps(mean) if hits or not going else 'not yet'} "
                       f"({hits}/{len(res.curves) - going}"
                       + (f"; {going} under way)" if going else ")"))
        if any_cell:
            lines.append("| " + " | ".join(row) + " |")
    return lines + [""], to_full


def _speedups(page: _Page, to_full: dict[str, float | None]) -> list[str]:
    study = page.study
    if not study.speedups:
        return []
    lines = ["## Speed-ups to 100 %", "",
             ("Steps the baseline needs over the steps the method needs, averaged over the "
              "groups where both got there."), "",
             "| method / baseline | ours | paper |", "|---|---:|---:|"]
    for (mkey, bkey), paper in study.speedups.items():
        both = [g for g in study.groups
                if to_full.get(f"{g.key}/{bkey}") and to_full.get(f"{g.key}/{mkey}")]
        ratios = [to_full[f"{g.key}/{bkey}"] / to_full[f"{g.key}/{mkey}"] for g in both]
        ours = (f"{np.mean(ratios):.2f}× ({', '.join(g.label for g in both)})" if ratios
                else "not measurable yet")
        lines.append(f"| {study.method(mkey).label} / {study.method(bkey).label} | {ours} | {paper}× |")
    return lines + [""]


def _figures(page: _Page) -> list[str]:
    figs = []
    for spec in page.study.figures:
        path = plot_study_figure(page.study, page.results, spec.key, page.img_dir / f"{spec.key}.png",
                                 page.budget, page.window)
        if path is not None:
            figs.append((spec, path))
    if not figs:
        return []
    lines = ["## Figures", ""]
    for spec, path in figs:
        lines += [f"![{spec.title}]({path.relative_to(page.out.parent).as_posix()})", ""]
    return lines


def _first_visits(page: _Page) -> list[str]:
    """Where each method went: the lowest seed's first-visit map in the study's map group."""
    study, group = page.study, page.study.heatmap_group
    if group is None:
        return []
    maps = []
    for mkey in study.method_keys():
        res = page.results.get(f"{group}/{mkey}")
        if res is None:
            continue
        seed, run = res.lowest_seed()
        if (run / "exploration" / "visits.npz").is_file():
            maps.append(heatmaps.plot_heatmap(run, page.img_dir / f"{group}_{mkey}_first_visits.png",
                                     title=f"{study.method(mkey).label}, seed {seed}"))
    if not maps:
        return []
    return ([f"## First visits: {study.group(group).label}", "",
             ("The training step at which each cell of the map was first visited "
              "(any env), at the end of the run so far."), ""]
            + [f"![]({m.relative_to(page.out.parent).as_posix()})" for m in maps] + [""])


def _runs(page: _Page) -> list[str]:
    lines = ["## Runs", "", ("Training time per seed: the mean over the seeds that finished "
                             "the budget; a seed under way is named with its steps so far."), "",
             "| cell | seeds | steps (least) | training time per seed |", "|---|---|---:|---:|"]
    for key, res in sorted(page.results.items()):
        lines.append(f"| {key} | {', '.join(map(str, res.seeds))} | {res.reached:,} | "
                     f"{_time_per_seed(res, page.budget)} |")
    return lines + [""]
