"""The numbers README, docs/ and the config comments quote are those of the committed
files, every relative link of README and docs/ resolves, and README stays a front page."""

from __future__ import annotations

import re
from pathlib import Path

import pandas as pd
import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
PAGES = sorted((ROOT / "docs").glob("*.md"))
DOCUMENTS = [README, *PAGES]
HISTORIES = sorted((ROOT / "results" / "diagnostics").glob("*/HISTORY.md"))

FENCE = re.compile(r"^```.*?^```", re.S | re.M)
INLINE_CODE = re.compile(r"`[^`\n]*`")
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")
HEADING = re.compile(r"^(#{1,6})\s+(.+?)\s*#*\s*$", re.M)


def _overlays_named(text: str) -> set[str]:
    return set(re.findall(r"`(\w+)`", text))


def _wall_range(task: str) -> tuple[str, str]:
    manifest = pd.read_csv(ROOT / "results" / "manifest.csv")
    seconds = manifest[manifest["run"].str.startswith(f"{task}_")]["wall_time_s"]
    return f"{int(seconds.min()):,}", f"{int(seconds.max()):,}"


def _holding(marker: str) -> str:
    """The text of the one document (README or a page of docs/) that holds ``marker``."""
    holders = [p.read_text() for p in DOCUMENTS if marker in p.read_text()]
    assert len(holders) == 1, f"{marker!r} is in {len(holders)} of README and docs/"
    return holders[0]


def _section(text: str, heading: str) -> str:
    """The text under ``heading`` up to the next heading of its level or above."""
    start = text.index(heading + "\n")
    level = len(heading) - len(heading.lstrip("#"))
    rest = text[start + len(heading):]
    end = re.search(rf"^#{{1,{level}}} ", rest, re.M)
    return rest[:end.start()] if end else rest


def github_slug(heading: str) -> str:
    """GitHub's anchor for a heading: lowercase, punctuation dropped except ``-`` and
    ``_``, each space a ``-``."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def _anchors(path: Path) -> set[str]:
    """Every heading's anchor in ``path``, a repeated one numbered as GitHub does."""
    seen: dict[str, int] = {}
    out = set()
    for _, title in HEADING.findall(FENCE.sub("", path.read_text())):
        slug = github_slug(title)
        out.add(f"{slug}-{seen[slug]}" if slug in seen else slug)
        seen[slug] = seen.get(slug, 0) + 1
    return out


def _relative_links(path: Path) -> list[str]:
    text = INLINE_CODE.sub("", FENCE.sub("", path.read_text()))
    return [t for t in LINK.findall(text) if not re.match(r"[a-z][a-z0-9+.-]*:", t)]


def _broken_links(path: Path) -> list[str]:
    broken = []
    for target in _relative_links(path):
        file, _, anchor = target.partition("#")
        dest = (path.parent / file).resolve() if file else path
        if not dest.exists():
            broken.append(f"{target} (no such file)")
        elif anchor and dest.suffix == ".md" and anchor not in _anchors(dest):
            broken.append(f"{target} (no heading with that anchor)")
    return broken


def test_readme_or_docs_and_config_yaml_name_every_experiment_overlay():
    overlays = {p.stem for p in (ROOT / "conf" / "experiment").glob("*.yaml")}
    text = _holding("`experiment` overlays")
    sentence = text[text.index("`experiment` overlays"):]
    sentence = sentence[:sentence.index("Every value")]
    assert _overlays_named(sentence) - {"experiment"} == overlays
    config = (ROOT / "conf" / "config.yaml").read_text()
    line = next(x for x in config.splitlines() if "- experiment:" in x)
    assert set(re.findall(r"\b(\w+)\b", line.split("#", 1)[1])) >= overlays


def test_the_wall_times_of_experiment_cpu_quoted_are_those_of_results_manifest():
    cpu = (ROOT / "conf" / "experiment" / "cpu.yaml").read_text()
    readme = README.read_text()
    for task in ("trp", "thermal"):
        low, high = _wall_range(task)
        assert f"{low}-{high} s a {'TRP' if task == 'trp' else task} run" in cpu
        assert f"{low}–{high} s" in readme
    assert "85 minutes" not in cpu
    assert not [p.name for p in DOCUMENTS if "41 minutes" in p.read_text()]


def test_the_minutes_quoted_for_experiment_quick_are_in_the_measured_figures():
    quick = (ROOT / "conf" / "experiment" / "quick.yaml").read_text()
    performance = (ROOT / "docs" / "performance.md").read_text()
    measured = _section(performance, "## Measured figures")
    history = "".join(p.read_text() for p in HISTORIES)
    quoted = re.findall(r"(\d+(?:\.\d+)?) min\b", quick)
    assert quoted and all(f"{m} min" in measured + history for m in quoted)
    latest = re.findall(r"(\d+(?:\.\d+)?) min\b", _section(
        performance, "### `experiment=quick` on MuJoCo 4.1 (2026-12-17)"))
    assert latest and f"{latest[0]} min on MuJoCo 4.1" in quick
    assert "10 minutes" not in quick


@pytest.mark.parametrize("heading", ["## Install", "## Test"])
def test_the_measured_times_in_readmes_install_and_test_are_in_that_days_diagnostics(
        heading):
    section = _section(README.read_text(), heading)
    sentences = [x for x in section.splitlines() if x.startswith("Measured ")]
    assert len(sentences) == 1, f"README's {heading} has no one line starting 'Measured'"
    first = re.match(r"Measured (\d{4}-\d{2}-\d{2}) ", sentences[0])
    assert first, f"README's {heading}: 'Measured' is not followed by a date (YYYY-MM-DD)"
    dates = sorted(set(re.findall(r"\d{4}-\d{2}-\d{2}", sentences[0])))
    files = sorted(p for date in dates
                   for p in (ROOT / "results" / "diagnostics").glob(f"{date}_*/*"))
    committed = "".join(p.read_text() for p in files if p.suffix in {".md", ".txt"})
    minutes = re.findall(r"(\d+(?:\.\d+)?(?:–\d+(?:\.\d+)?)?) min\b", sentences[0])
    assert minutes
    missing = [m for m in minutes if f"{m} min" not in committed]
    assert not missing, f"{missing} of {heading} not in results/diagnostics/{dates}_*/"


def test_github_slugs_drop_punctuation_but_keep_hyphens_and_underscores():
    assert github_slug("MuJoCo 3.17 → 4.1 (2026-12-16)") == "mujoco-317--41-2026-12-16"
    assert github_slug("`experiment=quick` on MuJoCo 4.1") == "experimentquick-on-mujoco-41"
    assert github_slug("The ladder (issue 29)") == "the-ladder-issue-29"
    assert github_slug("agent.obs_norm: what it does") == "agentobs_norm-what-it-does"


@pytest.mark.parametrize("path", DOCUMENTS, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_every_relative_link_resolves_anchors_included(path):
    assert _broken_links(path) == []


def test_a_broken_link_or_anchor_is_reported(tmp_path):
    (tmp_path / "other.md").write_text("# Other\n\n## A section: `x` (1.2)\n")
    page = tmp_path / "page.md"
    page.write_text("[ok](other.md#a-section-x-12) [self](#page) [gone](nowhere.md)\n"
                    "[bad](other.md#a-section) `[code](ignored.md)`\n\n# Page\n")
    assert _broken_links(page) == ["nowhere.md (no such file)",
                                   "other.md#a-section (no heading with that anchor)"]


def test_readme_is_a_front_page_that_links_every_page_of_docs():
    lines = README.read_text().splitlines()
    assert len(lines) <= 300
    title = next(i for i, x in enumerate(lines) if x.startswith("# "))
    first_run = lines.index("python train.py experiment=quick")
    assert first_run - title <= 40
    table = next(i for i, x in enumerate(lines) if x.startswith("| task | reward |"))
    assert table + 1 < 150
    where_next = _section(README.read_text(), "## Where next")
    linked = {t.partition("#")[0] for t in LINK.findall(where_next)}
    assert {f"docs/{p.name}" for p in PAGES} <= linked


def test_the_integrator_figures_in_the_docs_are_those_of_the_committed_summaries():
    docs = (ROOT / "docs" / "integrators.md").read_text()
    summaries = sorted((ROOT / "results" / "diagnostics").glob("*_amd-integrators/summary.md"))
    rows = {line for path in summaries for line in path.read_text().splitlines()}
    quoted = [line for line in docs.splitlines()
              if line.startswith(("| trp |", "| thermal |"))]
    assert len(summaries) >= 2 and quoted
    assert [line for line in quoted if line not in rows] == []
