"""Generate the results pages from the files in ``docs/results/`` (nothing is copied or committed).

The commands that regenerate the results (``make readme``: ``battery-adv
reproduce``, ``robustness``, ``train-adversary --report``, ``train-controller
--report``, ``bench``) write Markdown, CSV, JSON and PNG files there. At build
time each Markdown report becomes a page at its own path (so its relative image
links keep working), given a title and followed by the other files of its
folder: the figures it does not show already, and links to the data files. An
overview page lists them all; ``results/SUMMARY.md`` is the section's navigation.
"""

from __future__ import annotations

from pathlib import Path

import mkdocs_gen_files

DOCS = Path(__file__).resolve().parents[1]
RESULTS = DOCS / "results"

#: Page titles of the reports, by path under ``docs/results`` (a report that starts with a
#: ``# heading`` keeps it; an unknown report is titled by its file name).
TITLES = {
    "report.md": "Paper reproduction (Sec. IV)",
    "robustness/robustness.md": "Robustness report, every row",
    "adversary/adversary_report.md": "Learned adversaries",
    "rl_victim/rl_victim_report.md": "An RL controller as a victim",
    "bench.md": "Benchmarks",
}

#: What regenerates each report (shown on its page).
COMMANDS = {
    "report.md": "battery-adv reproduce --out docs/results --readme README.md",
    "robustness/robustness.md": "battery-adv robustness --out docs/results/robustness --json "
    "--closed-loop --rl-model ... --rl-adv-model ... --learned-model ... "
    "--readme docs/robustness.md",
    "adversary/adversary_report.md": "battery-adv train-adversary --report --out "
    "docs/results/adversary",
    "rl_victim/rl_victim_report.md": "battery-adv train-controller --report --timesteps 100000 "
    "--out docs/results/rl_victim",
    "bench.md": "battery-adv bench --readme docs/guide/bench.md > docs/results/bench.md",
}

#: Fragments that other pages include, not pages of their own.
FRAGMENTS = {"readme_section.md"}

DATA_SUFFIXES = {".csv", ".json"}


def reports(results: Path = RESULTS) -> list[Path]:
    """The Markdown reports under ``results``, in the order of `TITLES`, then by name."""
    found = [
        p
        for p in sorted(results.rglob("*.md"))
        if p.relative_to(results).as_posix() not in FRAGMENTS
    ]
    order = list(TITLES)

    def rank(path: Path) -> tuple[int, str]:
        rel = path.relative_to(results).as_posix()
        return (order.index(rel) if rel in order else len(order), rel)

    return sorted(found, key=rank)


def title(path: Path, text: str, results: Path = RESULTS) -> tuple[str, str]:
    """The page title of a report and its text without a leading ``# heading``."""
    first, _, rest = text.partition("\n")
    rel = path.relative_to(results).as_posix()
    if first.startswith("# "):
        return TITLES.get(rel, first[2:].strip()), rest
    return TITLES.get(rel, path.stem.replace("_", " ").capitalize()), text


def own_figures(folder: Path) -> list[Path]:
    """The PNG files of ``folder`` and of its sub-folders that hold no report of their own."""
    found = []
    for figure in sorted(folder.rglob("*.png")):
        between = figure.parent.relative_to(folder).parents[:-1]  # the sub-folders crossed
        crossed = [folder / figure.parent.relative_to(folder)] if figure.parent != folder else []
        crossed += [folder / p for p in between]
        if not any(any(d.glob("*.md")) for d in crossed):
            found.append(figure)
    return found


def extras(path: Path, text: str, results: Path = RESULTS) -> str:
    """The figures of the report's folder that it does not show, and links to its data files."""
    folder = path.parent
    # the folder's figures and data files go to its first report (report.md before bench.md)
    if next(r for r in reports(results) if r.parent == folder) != path:
        return ""
    figures = [f for f in own_figures(folder) if f.relative_to(folder).as_posix() not in text]
    data = sorted(f for f in folder.iterdir() if f.suffix in DATA_SUFFIXES)
    lines = []
    if figures:
        lines += ["## Figures", ""]
        lines += [f"![{f.stem}]({f.relative_to(folder).as_posix()})\n" for f in figures]
    if data:
        lines += ["## Data files", ""]
        lines += [f"- [`{f.name}`]({f.name})" for f in data]
        lines.append("")
    return "\n".join(lines)


def page(path: Path, results: Path = RESULTS) -> tuple[str, str]:
    """The title and Markdown of the page of one report."""
    text = path.read_text(encoding="utf-8")
    name, body = title(path, text, results)
    rel = path.relative_to(results).as_posix()
    head = [f"# {name}", ""]
    if rel in COMMANDS:
        head += [
            f"Generated from `docs/results/{rel}`, written by `{COMMANDS[rel]}`.",
            "",
        ]
    return name, "\n".join(head) + body.strip() + "\n\n" + extras(path, body, results)


def main() -> None:
    """Write a page per report, the overview and the navigation."""
    nav = ["- [Overview](index.md)", "- [Robustness summary](../robustness.md)"]
    overview = [
        "# Results",
        "",
        "Every number of these pages is read from a file in `docs/results/` that a command of",
        "the package wrote; the pages are generated from those files when the site is built.",
        "`make readme` regenerates the paper reproduction and the benchmarks.",
        "",
        "- [Robustness summary](../robustness.md): the headline tables of `battery-adv robustness`",
    ]
    for path in reports():
        rel = path.relative_to(RESULTS).as_posix()
        name, text = page(path)
        with mkdocs_gen_files.open(f"results/{rel}", "w") as out:
            out.write(text)
        nav.append(f"- [{name}]({rel})")
        overview.append(f"- [{name}]({rel}): `docs/results/{rel}`")
    with mkdocs_gen_files.open("results/index.md", "w") as out:
        out.write("\n".join(overview) + "\n")
    with mkdocs_gen_files.open("results/SUMMARY.md", "w") as out:
        out.write("\n".join(nav) + "\n")


if __name__ in {"__main__", "<run_path>"}:  # run by mkdocs-gen-files
    main()
