"""Keep the documentation site's code running and its generators honest.

Every guide page's ```python blocks are executed in order in one namespace
(as tests/test_readme.py does for the README), and its ``>>>`` examples are
run as doctests. A page that holds ``<!-- docs-test: skip -->`` is not run
(none does today: long trainings are shown as ```bash or ```py blocks instead).
The site itself is built by ``make docs`` (``mkdocs build --strict``), which
``make test`` runs before the tests.
"""

import doctest
import importlib
import os
import re
import runpy
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
#: The hand-written pages (docs/results/ holds command outputs, docs/_gen/ the generators).
PAGES = sorted(
    p
    for p in DOCS.rglob("*.md")
    if not p.relative_to(DOCS).parts[0].startswith(("results", "_gen"))
)
SKIP = "<!-- docs-test: skip -->"


def _blocks(text: str) -> list[str]:
    return re.findall(r"```python\n(.*?)```", text, flags=re.S)


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.relative_to(DOCS).as_posix())
def test_page_python_blocks_run(page, tmp_path, pjm_dir, monkeypatch):
    text = page.read_text(encoding="utf-8")
    if SKIP in text:
        pytest.skip(f"{page.name} is marked {SKIP}")
    monkeypatch.setenv("BATTERY_ADV_DATA", os.fspath(pjm_dir))
    monkeypatch.chdir(tmp_path)
    namespace: dict = {"__name__": "docs"}
    for index, block in enumerate(_blocks(text)):  # later blocks may use names defined earlier
        exec(compile(block, f"{page.relative_to(ROOT)}[block {index}]", "exec"), namespace)


DOCTEST_PAGES = [p for p in PAGES if ">>> " in p.read_text(encoding="utf-8")]


@pytest.mark.parametrize("page", DOCTEST_PAGES, ids=lambda p: p.relative_to(DOCS).as_posix())
def test_page_doctests(page, tmp_path, pjm_dir, monkeypatch):
    text = page.read_text(encoding="utf-8")
    test = doctest.DocTestParser().get_doctest(text, {"__name__": "docs"}, page.name, None, 0)
    if SKIP in text:
        pytest.skip(f"{page.name} is marked {SKIP}")
    monkeypatch.setenv("BATTERY_ADV_DATA", os.fspath(pjm_dir))
    monkeypatch.chdir(tmp_path)
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    runner.run(test)
    assert runner.summarize(verbose=False).failed == 0


def test_every_guide_has_code():
    guides = sorted((DOCS / "guide").glob("*.md"))
    assert len(guides) >= 10, "a guide per layer"
    for guide in guides:
        text = guide.read_text(encoding="utf-8")
        assert _blocks(text) or ">>> " in text, f"{guide.name} has no runnable code"


def _generator(name: str) -> dict:
    return runpy.run_path(os.fspath(DOCS / "_gen" / f"{name}.py"), run_name="docs_test")


def test_reference_covers_every_exported_name():
    gen = _generator("gen_reference")
    packages = gen["packages"]()
    names = {p.__name__ for p in packages}
    assert {"battery_adv_env", "battery_adv_env.control", "agents"} <= names
    entries = gen["plan"](packages)
    owner = gen["home"](entries)
    for package in packages:
        page = gen["render"](package, entries[package.__name__], owner)
        for name, target in entries[package.__name__]:
            assert f"`{name}`" in page or f"::: {target}" in page, (package.__name__, name)


def test_results_pages_come_from_docs_results():
    gen = _generator("gen_results")
    reports = gen["reports"]()
    rel = [p.relative_to(DOCS / "results").as_posix() for p in reports]
    assert rel[0] == "report.md"
    assert "robustness/robustness.md" in rel
    assert "readme_section.md" not in rel
    name, text = gen["page"](reports[0])
    assert text.startswith(f"# {name}\n")
    assert "fig2_cost.png" in text


def test_home_page_links_point_into_the_site():
    gen = _generator("gen_index")
    home = gen["home_page"]((ROOT / "README.md").read_text(encoding="utf-8"))
    assert "](docs/" not in home
    assert "](guide/control.md)" in home
    assert "](gallery/ppo_rl_ready.md)" in home


def _resolves(dotted: str) -> bool:
    parts = dotted.split(".")
    for cut in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:cut]))
        except ImportError:
            continue
        try:
            for attr in parts[cut:]:
                obj = getattr(obj, attr)
        except AttributeError:
            return False
        return True
    return False


DOTTED = re.compile(r"\b((?:battery_adv_env|agents)(?:\.[A-Za-z_]\w*)+)")


@pytest.mark.parametrize(
    "page",
    [*PAGES, ROOT / "README.md"],
    ids=lambda p: p.relative_to(ROOT).as_posix(),
)
def test_named_modules_and_objects_exist(page):
    text = page.read_text(encoding="utf-8")
    names = sorted({m.group(1) for m in DOTTED.finditer(text)} - {"agents.md"})
    missing = [name for name in names if not _resolves(name)]
    assert not missing, f"{page.name} names what the package does not have: {missing}"
