"""Generate the API reference: one page per package that declares ``__all__``.

Run by mkdocs-gen-files at build time (nothing it writes is committed). It walks
the `battery_adv_env` and `agents` packages with `pkgutil`, and for every package
whose ``__init__`` has ``__all__`` writes ``reference/<package>.md``: the
package's docstring, then ``::: <where it is defined>`` for each exported name
(the packages export lazily, so each name is resolved to the module that defines
it, which is where mkdocstrings reads it). A name exported by several packages
is documented once, on the page of the deepest package that exports it, and the
others link to it. ``reference/SUMMARY.md`` is the section's navigation.
"""

from __future__ import annotations

import ast
import importlib
import inspect
import pkgutil
import sys
from pathlib import Path
from types import ModuleType

import griffe
import mkdocs_gen_files

#: The top-level packages whose sub-packages are documented.
ROOTS = ("battery_adv_env", "agents")


def packages(roots: tuple[str, ...] = ROOTS) -> list[ModuleType]:
    """Every package under ``roots`` (the roots included) that declares ``__all__``, in order."""
    found = []
    for root in roots:
        top = importlib.import_module(root)
        names = [root] + [
            info.name
            for info in pkgutil.walk_packages(top.__path__, prefix=f"{root}.")
            if info.ispkg
        ]
        for name in sorted(names):
            module = importlib.import_module(name)
            if isinstance(getattr(module, "__all__", None), (list, tuple)):
                found.append(module)
    return found


def _assignment(module: ModuleType, name: str) -> ast.stmt | None:
    """The top-level statement of ``module``'s source that assigns ``name`` (tuples included)."""
    file = getattr(module, "__file__", None)
    if not file or not file.endswith(".py"):
        return None
    tree = ast.parse(Path(file).read_text(encoding="utf-8"))
    for node in tree.body:
        targets = node.targets if isinstance(node, ast.Assign) else [getattr(node, "target", None)]
        for t in targets:
            names = t.elts if isinstance(t, ast.Tuple) else [t]
            if any(isinstance(n, ast.Name) and n.id == name for n in names):
                return node
    return None


def _comment(module: ModuleType, node: ast.stmt) -> str:
    """The ``#:`` comment lines just above ``node`` in ``module``'s source."""
    lines = Path(module.__file__).read_text(encoding="utf-8").splitlines()[: node.lineno - 1]
    found: list[str] = []
    while lines and lines[-1].lstrip().startswith("#:"):
        found.insert(0, lines.pop().lstrip()[2:].strip())
    return " ".join(found)


def is_documented_object(obj: object) -> bool:
    """True for what mkdocstrings renders (classes, functions); constants get a table row."""
    return isinstance(obj, type) or (callable(obj) and hasattr(obj, "__qualname__"))


def constant(package: ModuleType, name: str) -> tuple[str, str, str]:
    """``(defining module, value, description)`` of a constant that ``package`` exports."""
    obj = getattr(package, name)
    prefix = package.__name__
    for module_name, module in sorted(sys.modules.items()):
        if module_name == prefix or module_name.startswith(prefix + "."):
            node = vars(module).get(name) is obj and _assignment(module, name)
            if node:
                value = repr(obj)
                value = value if len(value) <= 80 else value[:77] + "..."
                return module_name, value, _comment(module, node)
    return prefix, repr(obj)[:80], ""


def _lookup(module: ModuleType, qualname: str) -> object:
    obj: object = module
    for part in qualname.split("."):
        obj = getattr(obj, part, None)
    return obj


def target(package: ModuleType, name: str) -> str:
    """The dotted path of the object that ``package`` exports as ``name``, where it is defined."""
    obj = getattr(package, name)
    module_name = getattr(obj, "__module__", None)
    qualname = getattr(obj, "__qualname__", None)
    if (
        isinstance(module_name, str)
        and isinstance(qualname, str)
        and "<" not in qualname
        and module_name.split(".")[0] in ROOTS
        and module_name in sys.modules
        and _lookup(sys.modules[module_name], qualname) is obj
    ):
        return f"{module_name}.{qualname}"
    module_name, _, _ = constant(package, name)
    return f"{module_name}.{name}"


def static_paths(roots: tuple[str, ...] = ROOTS) -> set[str]:
    """The dotted paths of every class and function griffe finds in the sources of ``roots``."""
    found: set[str] = set()

    def walk(obj: griffe.Object) -> None:
        for member in obj.members.values():
            if member.is_alias:
                continue
            found.add(member.path)
            if member.is_module or member.is_class:
                walk(member)

    for root in roots:
        walk(griffe.load(root, resolve_aliases=False))
    return found


def runtime_section(name: str, obj: object) -> list[str]:
    """A section for an object built at run time (griffe cannot read it from the source)."""
    try:
        signature = f"{name}{inspect.signature(obj)}"
    except (TypeError, ValueError):
        signature = name
    kind = "class" if isinstance(obj, type) else "def"
    doc = inspect.getdoc(obj) or ""
    return [
        f"## `{name}`",
        "",
        f"Built at run time by `{getattr(obj, '__module__', '?')}` (its docstring as written):",
        "",
        "```text",
        f"{kind} {signature}",
        "",
        doc,
        "```",
        "",
    ]


def page_path(package: ModuleType) -> str:
    """The reference page of ``package``, relative to the docs."""
    return f"reference/{package.__name__}.md"


def plan(pkgs: list[ModuleType]) -> dict[str, list[tuple[str, str]]]:
    """``{package: [(name, target), ...]}`` for the exported names of each package."""
    return {pkg.__name__: [(name, target(pkg, name)) for name in pkg.__all__] for pkg in pkgs}


def home(entries: dict[str, list[tuple[str, str]]]) -> dict[str, str]:
    """``{target: package}``: the deepest package exporting each target documents it."""
    owner: dict[str, str] = {}
    for package, names in entries.items():
        for _, path in names:
            best = owner.get(path)
            deeper = best is None or (path.startswith(package + ".") and len(package) > len(best))
            if deeper:
                owner[path] = package
    return owner


def render(
    package: ModuleType,
    names: list[tuple[str, str]],
    owner: dict[str, str],
    static: set[str] | None = None,
) -> str:
    """The Markdown of one reference page (``static``: the paths mkdocstrings can read)."""
    pkg, package = package, package.__name__
    lines = [
        f"# `{package}`",
        "",
        f"::: {package}",
        "    options:",
        "      members: false",
        "      show_root_heading: false",
        "      show_root_toc_entry: false",
        "",
    ]
    documented = [(n, p) for n, p in names if owner[p] == package]
    elsewhere = [(n, p) for n, p in names if owner[p] != package]
    objects = [(n, p) for n, p in documented if is_documented_object(getattr(pkg, n))]
    constants = [n for n, p in documented if not is_documented_object(getattr(pkg, n))]
    for name, path in objects:
        if static is None or path in static:
            lines.append(f"::: {path}\n")
        else:
            lines += runtime_section(name, getattr(pkg, name))
    if constants:
        lines += [
            "## Constants",
            "",
            "| name | value | defined in | meaning |",
            "|---|---|---|---|",
        ]
        for name in constants:
            module_name, value, text = constant(pkg, name)
            cell = value.replace("|", "\\|").replace("`", "'")
            lines.append(f"| `{name}` | `{cell}` | `{module_name}` | {text.replace('|', '/')} |")
        lines.append("")
    if elsewhere:
        lines += ["## Also exported here", ""]
        lines += [
            f"- `{name}`: see [`{owner[path]}`]({owner[path]}.md)" for name, path in elsewhere
        ]
        lines.append("")
    return "\n".join(lines)


def main() -> None:
    """Write the reference pages and their navigation."""
    pkgs = packages()
    entries = plan(pkgs)
    owner = home(entries)
    static = static_paths()
    nav = ["- [Command line](cli.md)"]
    for pkg in pkgs:
        path = page_path(pkg)
        with mkdocs_gen_files.open(path, "w") as page:
            page.write(render(pkg, entries[pkg.__name__], owner, static))
        depth = pkg.__name__.count(".")
        nav.append(f"{'    ' * depth}- [{pkg.__name__}]({Path(path).name})")
    with mkdocs_gen_files.open("reference/SUMMARY.md", "w") as summary:
        summary.write("\n".join(nav) + "\n")


if __name__ in {"__main__", "<run_path>"}:  # run by mkdocs-gen-files
    main()
