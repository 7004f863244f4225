"""Generate the site's home page from the README (nothing it writes is committed).

The README links to the site's sources as ``docs/...`` so that its links work
on a code host too; on the site those pages sit at the root, so the prefix goes.
A link to an example script points to its gallery page; a link to any other
repository file (not part of the site) keeps its words and shows the path.
"""

from __future__ import annotations

import re
from pathlib import Path

import mkdocs_gen_files

ROOT = Path(__file__).resolve().parents[2]
LINK = re.compile(r"(!?)\[([^\]]*)\]\(([^)\s]+)\)")


def _relink(match: re.Match) -> str:
    bang, words, url = match.groups()
    if re.match(r"[a-z]+://|#|mailto:", url):
        return match.group(0)
    if url.startswith("docs/"):
        return f"{bang}[{words}]({url.removeprefix('docs/')})"
    script = re.fullmatch(r"examples/(\w+)\.py", url)
    if script:
        return f"[{words}](gallery/{script.group(1)}.md)"
    return f"{words} (`{url}`)"


def home_page(readme: str) -> str:
    """The README's Markdown with its links rewritten for a page at the docs root."""
    return LINK.sub(_relink, readme)


def main() -> None:
    """Write ``index.md``."""
    with mkdocs_gen_files.open("index.md", "w") as page:
        page.write(home_page((ROOT / "README.md").read_text(encoding="utf-8")))


if __name__ in {"__main__", "<run_path>"}:  # run by mkdocs-gen-files
    main()
