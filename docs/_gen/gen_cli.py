"""Generate the command-line reference: the ``--help`` of every ``battery-adv`` command.

Run by mkdocs-gen-files at build time from the parser itself
(`battery_adv_env.cli.build_parser`), so the page cannot drift from the flags.
"""

from __future__ import annotations

import argparse
import os

import mkdocs_gen_files


def commands(
    parser: argparse.ArgumentParser, prefix: str = ""
) -> list[tuple[str, argparse.ArgumentParser]]:
    """``[(command line, parser), ...]`` for the parser and its sub-commands, depth first."""
    name = prefix or parser.prog
    found = [(name, parser)]
    for action in parser._actions:  # argparse has no public accessor for sub-parsers
        if isinstance(action, argparse._SubParsersAction):
            for sub_name, sub in action.choices.items():
                found += commands(sub, f"{name} {sub_name}")
    return found


def main() -> None:
    """Write ``reference/cli.md``."""
    os.environ["COLUMNS"] = "100"  # argparse wraps its help to the terminal width
    from battery_adv_env.cli.main import build_parser

    lines = [
        "# Command line: `battery-adv`",
        "",
        "The `--help` of every command, generated from the parser when the site is built.",
        "The [command-line guide](../guide/cli.md) says what the commands are for.",
        "",
    ]
    for name, parser in commands(build_parser()):
        lines += [f"## `{name}`", "", "```text", parser.format_help().rstrip(), "```", ""]
    with mkdocs_gen_files.open("reference/cli.md", "w") as page:
        page.write("\n".join(lines))


if __name__ in {"__main__", "<run_path>"}:  # run by mkdocs-gen-files
    main()
