"""The figures command redraws the results from run files and tabulates them exactly.

The fixture is a small ``results/``-like folder written by hand: TRP with two rewards
x two seeds (one run finished without its ``summary.json``, one still running), one
thermal run, a folder that never logged, the random policy's episodes and a manifest.
Every expected number below is worked out by hand from those files.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pandas as pd
import pytest
import yaml

from neural_homeostat.experiments import figures
from neural_homeostat.experiments.analysis import results
from neural_homeostat.training.metrics import columns

REPO_RESULTS = Path(__file__).resolve().parents[2] / "results"
FRAMES_PER_ITERATION = 1000


def _write_run(root: Path, name: str, task: str, reward: str, seed: int,
               train_length: list[float], deaths: list[float],
               evals: dict[int, tuple[float, float, float]],
               episodes: list[int] | None, iterations: int = 4) -> None:
    """A run directory as ``train.py`` writes it: ``evals`` maps an iteration to the
    test episodes' (mean, min, max) length; ``episodes`` (the final evaluation's
    lengths) go into ``summary.json``, None: no summary."""
    run = root / name
    run.mkdir(parents=True)
    env = {"name": task, **({"climate": "random"} if task == "thermal" else {})}
    (run / "config.yaml").write_text(yaml.safe_dump({
        "env": env, "reward": {"name": reward}, "seed": seed, "iterations": iterations,
        "eval": {"interval": 2, "episodes": 3, "max_steps": 60000}}))
    kinds = ("blue", "red") if task == "trp" else ("green",)
    rows = []
    for i, (length, dead) in enumerate(zip(train_length, deaths), start=1):
        row = {c: math.nan for c in columns(kinds)}
        row.update({"iteration": i, "frames": i * FRAMES_PER_ITERATION,
                    "train/episode_length_mean": length,
                    "train/deaths_cumulative": dead})
        if task == "trp":  # thermal runs log no times here: they get no hours figure
            row.update({"train/time_collect_s": 1800.0, "train/time_update_s": 900.0})
        if i in evals:
            mean, low, high = evals[i]
            row.update({"eval/length_mean": mean, "eval/length_min": low,
                        "eval/length_max": high})
        rows.append(row)
    pd.DataFrame(rows, columns=list(columns(kinds))).to_csv(run / "metrics.csv",
                                                              index=False)
    if episodes is not None:
        (run / "summary.json").write_text(json.dumps({
            "iteration": len(train_length), "frames": len(train_length) * 1000,
            "task": task, "reward": reward, "seed": seed,
            "eval": {"eval/length_mean": sum(episodes) / len(episodes)},
            "episodes": [{"length": n, "return": 0.0, "end": "death"} for n in episodes],
            "train": {"deaths_cumulative": deaths[-1]}}))


def _make_results(root: Path) -> Path:
    root.mkdir(parents=True, exist_ok=True)
    _write_run(root, "trp_shaped_0", "trp", "shaped", 0, [100, 200, 300, 400],
               [10, 15, 18, 20], {2: (250, 200, 300), 4: (900, 800, 1000)},
               [800, 900, 1000])
    _write_run(root, "trp_shaped_1", "trp", "shaped", 1, [110, 210, 310, 410],
               [12, 20, 26, 30], {2: (260, 210, 310), 4: (700, 600, 800)},
               None)  # finished, summary.json not there
    _write_run(root, "trp_homeo_0", "trp", "homeo", 0, [90, 95, 99, 120],
               [20, 30, 35, 40], {2: (150, 100, 200), 4: (300, 100, 500)},
               [100, 300, 500])
    _write_run(root, "trp_homeo_1", "trp", "homeo", 1, [80, 85, 88], [15, 25, 33],
               {2: (200, 150, 250)}, None)  # still running: 3 of 4 iterations
    _write_run(root, "thermal_shaped_0", "thermal", "shaped", 0, [1000, 2000, 3000, 4000],
               [3, 4, 5, 5], {2: (3000, 2500, 3500), 4: (5000, 4000, 6000)},
               [4000, 5000, 6000])
    (root / "trp_cartpole_0").mkdir()  # never logged: skipped
    (root / "trp_cartpole_0" / "config.yaml").write_text("seed: 0\n")
    pd.DataFrame({
        "task": ["trp"] * 3 + ["thermal"] * 3, "climate": ["-"] * 3 + ["random"] * 2
        + ["sunny"], "weather": ["-"] * 3 + ["cloudy", "sunny", "sunny"],
        "seed": 0, "episode": [0, 1, 2, 0, 1, 0],
        "steps": [400, 500, 600, 1000, 1200, 50],
        "cause": "viability:blue", "max_steps": 60000, "seconds": 1.0,
    }).to_csv(root / "random_policy.csv", index=False)
    pd.DataFrame({
        "run": ["trp_shaped_0", "trp_shaped_1", "trp_homeo_0", "trp_homeo_1/",
                "thermal_shaped_0"],
        "command": ["python train.py experiment=tiny"] * 5, "commit": ["abc1234"] * 5,
        "machine": ["2 vCPU Xeon"] * 5, "wall_time_s": [60, 61, 62, "", 64],
        "notes": ["", "", "", "still running", ""],
    }).to_csv(root / "manifest.csv", index=False)
    return root


@pytest.fixture(scope="module")
def made(tmp_path_factory) -> tuple[Path, dict]:
    root = _make_results(tmp_path_factory.mktemp("results") / "results")
    return root, figures.figures(figures.FiguresConfig(results=str(root)))


def _files(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes()
            for p in sorted(root.rglob("*")) if p.is_file()}


# trp/shaped: seed 0's summary holds 800, 900, 1000 (mean 900, std 100); seed 1 has no
# summary: mean 700, 3 episodes in [600, 800], so its std is at most 100 * sqrt(3/2).
# Pooled over the 6 episodes around the mean 800: within 2 * 100² + 2 * 15000, between
# 3 * 100² + 3 * 100², over 5 degrees of freedom.
STD_SHAPED = math.sqrt((2 * 100 ** 2 + 2 * 15000 + 6 * 100 ** 2) / 5)
SE_SHAPED = math.sqrt(STD_SHAPED ** 2 / 6 + 100 ** 2 / 3)  # random: 400, 500, 600
# trp/homeo: seed 0's summary 100, 300, 500 (mean 300, std 200); seed 1 (running) at
# iteration 2: mean 200 in [150, 250], std at most 50 * sqrt(3/2); grand mean 250.
STD_HOMEO = math.sqrt((2 * 200 ** 2 + 2 * 3750 + 6 * 50 ** 2) / 5)
SE_HOMEO = math.sqrt(STD_HOMEO ** 2 / 6 + 100 ** 2 / 3)
# thermal/shaped: 4000, 5000, 6000 (std 1000); random (climate random): 1000, 1200.
SE_THERMAL = math.sqrt(1000 ** 2 / 3 + math.sqrt(20000) ** 2 / 2)
EXPECTED = {
    ("trp", "shaped"): {
        "runs": 2, "seeds": "0 1", "finished": 2, "iteration_min": 4, "iteration_max": 4,
        "frames_min": 4000, "frames_max": 4000, "test_length_mean": 800,
        "test_length_seed_min": 700, "test_length_seed_max": 900, "test_episodes": 6,
        "first_test_length_mean": 255, "first_iteration_min": 2,
        "first_iteration_max": 2,
        "test_spread_bounded_runs": 1, "test_length_std": STD_SHAPED,
        "test_length_min": 600, "test_length_max": 1000, "deaths_cumulative_mean": 25,
        "deaths_cumulative_min": 20, "deaths_cumulative_max": 30,
        "random_length_mean": 500, "random_length_std": 100, "random_episodes": 3,
        "difference": 300, "standard_error": SE_SHAPED, "z": 300 / SE_SHAPED,
        "learnt": "yes", "paper": "best (Fig. 3)"},
    ("trp", "homeo"): {
        "runs": 2, "seeds": "0 1", "finished": 1, "iteration_min": 2, "iteration_max": 4,
        "frames_min": 2000, "frames_max": 4000, "test_length_mean": 250,
        "test_length_seed_min": 200, "test_length_seed_max": 300, "test_episodes": 6,
        "first_test_length_mean": 175,  # seed 1's first evaluation is also its last
        "test_spread_bounded_runs": 1, "test_length_std": STD_HOMEO,
        "test_length_min": 100, "test_length_max": 500, "deaths_cumulative_mean": 32.5,
        "deaths_cumulative_min": 25, "deaths_cumulative_max": 40,
        "random_length_mean": 500, "difference": -250, "standard_error": SE_HOMEO,
        "z": -250 / SE_HOMEO, "learnt": "no (shorter)", "paper": "improves (Fig. 3)"},
    ("thermal", "shaped"): {
        "runs": 1, "seeds": "0", "finished": 1, "frames_max": 4000,
        "test_length_mean": 5000, "test_episodes": 3, "test_length_std": 1000,
        "test_spread_bounded_runs": 0, "deaths_cumulative_mean": 5,
        "random_length_mean": 1100,
        "random_length_std": math.sqrt(20000), "random_episodes": 2,
        "difference": 3900, "standard_error": SE_THERMAL, "z": 3900 / SE_THERMAL,
        "learnt": "yes", "paper": "survives (Fig. 5)"},
}


@pytest.mark.parametrize("key", sorted(EXPECTED))
def test_the_table_holds_the_numbers_worked_out_by_hand(made, key):
    root, _ = made
    written = pd.read_csv(root / results.TABLE_CSV, dtype={"seeds": str})
    row = written.set_index(["task", "reward"]).loc[key]
    for column, value in EXPECTED[key].items():
        if isinstance(value, str):
            assert row[column] == value, column
        else:
            assert row[column] == pytest.approx(value), column


def test_the_table_has_one_row_per_task_and_reward_in_the_papers_order(made):
    _, done = made
    assert list(zip(done["table"]["task"], done["table"]["reward"])) == [
        ("trp", "shaped"), ("trp", "homeo"), ("thermal", "shaped")]


def test_the_markdown_table_prints_the_same_numbers(made):
    root, _ = made
    text = (root / results.TABLE_MD).read_text()
    lines = text.splitlines()
    assert lines[0].startswith("| task | reward | runs (seeds) |")
    shaped = next(line for line in lines if line.startswith("| trp | shaped |"))
    cells = [c.strip() for c in shaped.strip("|").split("|")]
    assert cells == ["trp", "shaped", "2 (0, 1)", "2 of 2", "4", "4,000", "800",
                     "700–900", "255 (2)", f"6, {STD_SHAPED:,.1f}*", "600–1,000", "25 (20–30)",
                     "500 ± 100 (3)", f"{300 / SE_SHAPED:+.1f}", "yes", "best (Fig. 3)"]
    homeo = next(line for line in lines if line.startswith("| trp | homeo |"))
    assert "| 32.5 (25–40) |" in homeo and "| 2–4 |" in homeo


def test_a_run_still_running_enters_at_its_last_evaluation_and_is_named(made):
    root, done = made
    runs = done["runs"].set_index("run")
    assert runs.loc["trp_homeo_1", "eval_iteration"] == 2
    assert runs.loc["trp_homeo_1", "deaths_cumulative"] == 25  # not 33, of iteration 3
    assert runs.loc["trp_homeo_1", "status"] == "partial (3 of 4 iterations)"
    assert ("`trp_homeo_1`: partial (3 of 4 iterations), in the table at iteration 2"
            in (root / results.TABLE_MD).read_text())


def test_a_finished_run_without_summary_enters_with_the_widest_spread(made):
    _, done = made
    run = done["runs"].set_index("run").loc["trp_shaped_1"]
    assert bool(run["finished"]) and run["status"] == "all 4 iterations, no summary.json"
    assert run["test_episode_lengths"] == "" and run["test_episodes"] == 3
    assert bool(run["test_length_std_is_bound"])
    assert run["test_length_std"] == pytest.approx(100 * math.sqrt(3 / 2))


def test_each_run_carries_its_manifest_entry(made, tmp_path):
    root, done = made
    runs = pd.read_csv(root / results.TABLE_RUNS_CSV).set_index("run")
    assert runs.loc["thermal_shaped_0", "commit"] == "abc1234"
    assert runs.loc["thermal_shaped_0", "wall_time_s"] == 64
    assert runs.loc["trp_homeo_1", "notes"] == "still running"
    assert runs.loc["trp_shaped_0", "test_episode_lengths"] == "800 900 1000"
    assert done["warnings"] == []
    assert [s["run"] for s in done["skipped"]] == [str(root / "trp_cartpole_0")]


def test_every_task_gets_its_figures_against_iterations_frames_and_hours(made,
                                                                       assert_png):
    root, done = made
    names = sorted(p.name for p in done["figures"])
    assert names == ["thermal_frames.png", "thermal_iterations.png", "trp_frames.png",
                     "trp_hours.png", "trp_iterations.png"]
    for path in done["figures"]:
        assert path.parent == root / "figures"
        assert_png(path)


def test_the_command_prints_where_it_wrote_and_warns_of_unlisted_runs(tmp_path, command,
                                                                      capsys):
    root = _make_results(tmp_path / "results")
    manifest = pd.read_csv(root / "manifest.csv")
    manifest[manifest["run"] != "trp_shaped_1"].to_csv(root / "manifest.csv", index=False)
    out = tmp_path / "elsewhere"
    assert command(figures.main, f"results={root}", f"out={out}",
                   f"table={out / 'tables'}") == 0
    printed = capsys.readouterr()
    assert f"figure: {out / 'trp_iterations.png'}" in printed.out
    assert f"table: {out / 'tables' / 'table.md'}" in printed.out
    assert "warning: run trp_shaped_1 is not in" in printed.err
    assert not (root / "figures").exists() and not (root / "table.md").exists()


def _no_runs(tmp_path: Path) -> list[str]:
    (tmp_path / "results" / "empty_run").mkdir(parents=True)
    (tmp_path / "results" / "empty_run" / "config.yaml").write_text("seed: 0\n")
    return [f"results={tmp_path / 'results'}"]


def _out_is_a_file(tmp_path: Path) -> list[str]:
    root = _make_results(tmp_path / "results")
    (tmp_path / "taken").write_text("a file\n")
    return [f"results={root}", f"out={tmp_path / 'taken'}"]


def _out_under_a_file(tmp_path: Path) -> list[str]:
    root = _make_results(tmp_path / "results")
    (tmp_path / "taken").write_text("a file\n")
    return [f"results={root}", f"table={tmp_path / 'taken' / 'tables'}"]


def _bad_manifest(tmp_path: Path) -> list[str]:
    root = _make_results(tmp_path / "results")
    (root / "manifest.csv").write_text("run,commit\ntrp_shaped_0,abc\n")
    return [f"results={root}"]


@pytest.mark.parametrize("case, message", [
    (lambda tmp: [f"results={tmp / 'missing'}"], "no results folder"),
    (_no_runs, "no usable run in"),
    (_out_is_a_file, "is a file; expected a folder"),
    (_out_under_a_file, "cannot write table into"),
    (_bad_manifest, "lacks the column(s) command, machine, wall_time_s"),
    (lambda tmp: ["results=" + str(_make_results(tmp / "results")), "colour=red"],
     "colour"),
], ids=["missing folder", "no runs", "out is a file", "table under a file",
        "manifest without columns", "unknown option"])
def test_bad_input_exits_2_with_one_error_line_and_writes_nothing(tmp_path, command,
                                                                  capsys, case, message):
    argv = case(tmp_path)
    before = _files(tmp_path)
    assert command(figures.main, *argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1 and message in err, err
    assert _files(tmp_path) == before


COMMITTED = {"results": (REPO_RESULTS, None),
             "results/campaign": (REPO_RESULTS / "campaign",
                                  REPO_RESULTS / results.RANDOM_POLICY_FILE)}
"""The committed sets of results: the paper's learner at CPU scale, and issue 30's
campaign (its own folder and manifest; the random policy's episodes are results/'s)."""


def _committed_runs(folder: Path) -> int:
    if not folder.is_dir():
        return 0
    from neural_homeostat.runs.read import read_runs
    return len(read_runs(folder)[0])


@pytest.mark.parametrize("name", sorted(COMMITTED))
def test_the_committed_results_redraw(name, tmp_path, assert_png):
    folder, random_policy = COMMITTED[name]
    if _committed_runs(folder) == 0:
        pytest.skip(f"the repository's {name}/ holds no training run yet")
    done = figures.figures(figures.FiguresConfig(
        results=str(folder), out=str(tmp_path), table=str(tmp_path),
        random_policy=str(random_policy) if random_policy else None))
    assert done["figures"] and len(done["table"])
    for path in done["figures"]:
        assert_png(path)
    committed = folder / results.TABLE_MD
    if committed.is_file():
        extra = f" random_policy={random_policy.relative_to(REPO_RESULTS.parent)}" \
            if random_policy else ""
        assert (tmp_path / results.TABLE_MD).read_text() == committed.read_text(), (
            f"{name}/table.md is not what the committed runs give; rerun "
            f"`python -m neural_homeostat.experiments.figures results={name}{extra}`")


@pytest.mark.parametrize("name", sorted(COMMITTED))
def test_readme_shows_the_committed_table_row_for_row(name):
    committed = COMMITTED[name][0] / results.TABLE_MD
    if not committed.is_file():
        pytest.skip(f"no committed {name} table")
    rows = [line for line in committed.read_text().splitlines() if line.startswith("|")]
    readme = (REPO_RESULTS.parent / "README.md").read_text().splitlines()
    start = readme.index(rows[2]) - 2  # ValueError: README lacks the table's first row
    assert readme[start:start + len(rows)] == rows, (
        f"README's table of {name} differs from {name}/table.md; paste the new table")


def test_a_results_folder_of_its_own_inside_results_is_left_out_until_named(tmp_path):
    root = _make_results(tmp_path / "results")
    inner = root / "campaign"
    _write_run(inner, "trp_biased_0", "trp", "biased", 0, [100, 200, 300, 400],
               [1, 2, 3, 4], {4: (500, 400, 600)}, [400, 500, 600])
    pd.DataFrame({"run": ["trp_biased_0"], "command": ["python train.py"],
                  "commit": ["abc1234"], "machine": ["2 vCPU"], "wall_time_s": [9]}
                 ).to_csv(inner / "manifest.csv", index=False)
    outer = figures.figures(figures.FiguresConfig(results=str(root)))
    assert "biased" not in set(outer["table"]["reward"]) and outer["warnings"] == []
    named = figures.figures(figures.FiguresConfig(
        results=str(inner), random_policy=str(root / "random_policy.csv")))
    assert list(named["table"]["reward"]) == ["biased"]
    assert named["table"]["random_episodes"].iloc[0] == 3


def test_redrawing_unchanged_results_leaves_every_file_as_it_was(tmp_path):
    root = _make_results(tmp_path / "results")
    figures.figures(figures.FiguresConfig(results=str(root)))
    before = _files(root)
    figures.figures(figures.FiguresConfig(results=str(root)))
    assert _files(root) == before  # command.json too, whose wall time would differ


def test_the_mean_curve_against_hours_never_runs_backwards():
    # Two runs of one reward at different speeds; the faster one logged no training
    # episode at iteration 2. The mean line's x there is still the mean of both runs.
    from matplotlib.figure import Figure

    from neural_homeostat.experiments.analysis.plots import curve_panel

    data = pd.DataFrame({
        "run": ["a"] * 3 + ["b"] * 3, "group": "shaped", "iteration": [1, 2, 3] * 2,
        "hours": [1.0, 2.0, 3.0, 3.0, 6.0, 9.0],
        "train_length": [10.0, math.nan, 30.0, 20.0, 40.0, 60.0]})
    ax = Figure().subplots()
    curve_panel(ax, data, "train_length", x="hours")
    mean = [line for line in ax.get_lines() if line.get_label().startswith("shaped")][0]
    assert list(mean.get_xdata()) == [2.0, 4.0, 6.0]
    assert list(mean.get_ydata()) == [15.0, 40.0, 45.0]
