"""Keep the README's code running.

Its ```python blocks are executed in order in one namespace, and its ``>>>``
examples are run as doctests.
"""

import doctest
import os
import re
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"
TEXT = README.read_text(encoding="utf-8")
BLOCKS = re.findall(r"```python\n(.*?)```", TEXT, flags=re.S)


def test_readme_python_blocks_run(tmp_path, pjm_dir, monkeypatch):
    assert len(BLOCKS) >= 2, "the README lost its usage examples"
    monkeypatch.setenv("BATTERY_ADV_DATA", os.fspath(pjm_dir))
    monkeypatch.chdir(tmp_path)
    namespace: dict = {"__name__": "readme"}
    for index, block in enumerate(BLOCKS):  # later blocks may use names defined earlier
        exec(compile(block, f"README.md[block {index}]", "exec"), namespace)


def test_readme_doctests(tmp_path, pjm_dir, monkeypatch):
    monkeypatch.setenv("BATTERY_ADV_DATA", os.fspath(pjm_dir))
    monkeypatch.chdir(tmp_path)
    parser = doctest.DocTestParser()
    test = parser.get_doctest(TEXT, {"__name__": "readme"}, "README.md", os.fspath(README), 0)
    assert test.examples, "the README lost its doctest examples"
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    runner.run(test)
    result = runner.summarize(verbose=False)
    assert result.failed == 0, f"{result.failed} README doctest example(s) failed"
