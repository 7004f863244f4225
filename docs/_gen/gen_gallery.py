"""Generate the examples gallery: a page per ``examples/*.py`` with its source and its output.

Run by mkdocs-gen-files at build time. Every script is run with its ``QUICK``
arguments (a module-level list of command-line arguments that keeps the run
short; ``tests/test_examples.py`` runs the same), in a scratch directory, and its
page shows the docstring, the arguments (the fields of its ``Args`` dataclass),
the source, what the quick run printed and the figures it wrote. A script that
fails fails the build. The runs are cached under ``.cache/gallery/``, keyed by
the script, its arguments and every source file of the packages, so a rebuild
with nothing changed does not run them again. ``BATTERY_ADV_DOCS_NO_RUN=1`` skips
the runs (pages without output, for a quick preview with ``mkdocs serve``).
"""

from __future__ import annotations

import ast
import hashlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import mkdocs_gen_files

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "examples"
CACHE = ROOT / ".cache" / "gallery"
#: Seconds a quick run may take before the build fails.
TIMEOUT = 300
#: Lines of a run's output shown (the rest is cut in the middle).
MAX_LINES = 60


@dataclass
class Script:
    """What the gallery reads from one example script (without importing it)."""

    path: Path
    title: str
    description: str
    quick: list[str]
    fields: list[tuple[str, str, str]]  # (name, default, help)


def read_script(path: Path) -> Script:
    """Parse the docstring, ``QUICK`` and the ``Args`` fields of an example script."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    doc = ast.get_docstring(tree) or path.stem
    title, _, description = doc.partition("\n")
    quick: list[str] = []
    fields: list[tuple[str, str, str]] = []
    for node in tree.body:
        targets = node.targets if isinstance(node, ast.Assign) else [getattr(node, "target", None)]
        if any(isinstance(t, ast.Name) and t.id == "QUICK" for t in targets):
            quick = [str(v) for v in ast.literal_eval(node.value)]
        if isinstance(node, ast.ClassDef) and node.name == "Args":
            body = node.body
            for i, item in enumerate(body):
                if isinstance(item, ast.AnnAssign) and isinstance(item.target, ast.Name):
                    default = ast.unparse(item.value) if item.value is not None else ""
                    nxt = body[i + 1] if i + 1 < len(body) else None
                    is_doc = isinstance(nxt, ast.Expr) and isinstance(nxt.value, ast.Constant)
                    help_text = str(nxt.value.value).strip() if is_doc else ""
                    fields.append((item.target.id, default, help_text))
    return Script(path, title.strip().rstrip("."), description.strip(), quick, fields)


def scripts() -> list[Script]:
    """Every example script, by name."""
    return [read_script(p) for p in sorted(EXAMPLES.glob("*.py"))]


def _sources_digest() -> str:
    digest = hashlib.sha256()
    for package in ("battery_adv_env", "agents"):
        for file in sorted((ROOT / package).rglob("*.py")):
            digest.update(file.relative_to(ROOT).as_posix().encode())
            digest.update(file.read_bytes())
    return digest.hexdigest()


def command(script: Script) -> list[str]:
    """The command line of the quick run (with the interpreter building the docs)."""
    return [sys.executable, os.fspath(script.path), *script.quick]


def environment() -> dict[str, str]:
    """The environment of the quick runs: this checkout first on the path, headless plots."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [os.fspath(ROOT), env.get("PYTHONPATH")]))
    env.setdefault("MPLBACKEND", "Agg")
    env.setdefault("OPENBLAS_NUM_THREADS", "1")
    return env


def run(script: Script, sources: str) -> dict:
    """Run a script's quick command in a scratch directory (or read the cached run)."""
    if os.environ.get("BATTERY_ADV_DOCS_NO_RUN"):
        return {"stdout": "(not run: BATTERY_ADV_DOCS_NO_RUN is set)", "seconds": 0, "figures": []}
    key = hashlib.sha256(
        "\0".join([script.path.read_text(encoding="utf-8"), *script.quick, sources]).encode()
    ).hexdigest()[:16]
    cached = CACHE / script.path.stem / key
    if (cached / "run.json").is_file():
        return json.loads((cached / "run.json").read_text(encoding="utf-8")) | {"dir": cached}
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        proc = subprocess.run(
            command(script),
            cwd=tmp,
            env=environment(),
            capture_output=True,
            text=True,
            timeout=TIMEOUT,
            check=False,
        )
        seconds = time.perf_counter() - start
        if proc.returncode != 0:
            raise RuntimeError(
                f"examples/{script.path.name} {' '.join(script.quick)} failed "
                f"(exit {proc.returncode}):\n{proc.stdout[-2000:]}\n{proc.stderr[-4000:]}"
            )
        if cached.parent.exists():
            shutil.rmtree(cached.parent)  # older runs of this script
        cached.mkdir(parents=True)
        figures = []
        for i, png in enumerate(sorted(Path(tmp).rglob("*.png"))):
            name = f"{i:02d}-{png.name}"
            shutil.copy(png, cached / name)
            figures.append([name, png.relative_to(tmp).as_posix()])
    record = {"stdout": proc.stdout, "seconds": round(seconds, 1), "figures": figures}
    (cached / "run.json").write_text(json.dumps(record), encoding="utf-8")
    return record | {"dir": cached}


def _shorten(text: str, limit: int = MAX_LINES) -> str:
    lines = text.rstrip().splitlines()
    if len(lines) <= limit:
        return "\n".join(lines)
    half = limit // 2
    return "\n".join([*lines[:half], f"... ({len(lines) - limit} lines cut) ...", *lines[-half:]])


def render(script: Script, record: dict) -> str:
    """The Markdown of the gallery page of one script."""
    name = script.path.name
    lines = [f"# {script.title}", "", f"`examples/{name}`", "", script.description, ""]
    if script.fields:
        lines += ["## Arguments", "", "| flag | default | meaning |", "|---|---|---|"]
        for field, default, help_text in script.fields:
            flag = "--" + field.replace("_", "-")
            cell = default.replace("|", "\\|")
            lines.append(f"| `{flag}` | `{cell}` | {help_text.replace('|', '/')} |")
        lines.append("")
    lines += ["## Source", "", "```py", script.path.read_text(encoding="utf-8").rstrip(), "```", ""]
    quick = " ".join(["python", f"examples/{name}", *script.quick])
    lines += [
        "## Output of a quick run",
        "",
        f"`{quick}` ({record['seconds']} s when this site was built; the tests run the same):",
        "",
        "```text",
        _shorten(record["stdout"]) or "(nothing printed)",
        "```",
        "",
    ]
    for stored, original in record["figures"]:
        lines += [f"![{original}]({script.path.stem}/{stored})", "", f"*{original}*", ""]
    return "\n".join(lines)


def main() -> None:
    """Run the scripts (two at a time) and write their pages and the gallery's index."""
    found = scripts()
    sources = _sources_digest()
    with ThreadPoolExecutor(max_workers=2) as pool:
        records = list(pool.map(lambda s: run(s, sources), found))
    index = [
        "# Examples",
        "",
        "Runnable scripts in `examples/` (CleanRL style: an `Args` dataclass, one `main()`).",
        "Each page shows the source and what a quick run printed and drew when the site was",
        "built; `tests/test_examples.py` runs every script with the same small arguments.",
        "",
    ]
    nav = ["- [Examples](index.md)"]
    for script, record in zip(found, records, strict=True):
        stem = script.path.stem
        with mkdocs_gen_files.open(f"gallery/{stem}.md", "w") as page:
            page.write(render(script, record))
        for stored, _ in record["figures"]:
            with mkdocs_gen_files.open(f"gallery/{stem}/{stored}", "wb") as png:
                png.write((record["dir"] / stored).read_bytes())
        index.append(f"- [{script.title}]({stem}.md): `examples/{script.path.name}`")
        nav.append(f"- [{script.title}]({stem}.md)")
    with mkdocs_gen_files.open("gallery/index.md", "w") as page:
        page.write("\n".join(index) + "\n")
    with mkdocs_gen_files.open("gallery/SUMMARY.md", "w") as page:
        page.write("\n".join(nav) + "\n")


if __name__ in {"__main__", "<run_path>"}:  # run by mkdocs-gen-files
    main()
