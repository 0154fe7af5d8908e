"""The command-line reference ``docs/cli.md``, generated from the ``drake-hoop`` parsers.

``python -m drake_hoop.app.clidoc --out docs/cli.md`` (or ``make docs``) rewrites the page;
without ``--out`` the page goes to stdout. The page is made by walking
`drake_hoop.app.cli.build_parser` and every subparser below it (also nested ones such as
``campaign KIND``): for each command its usage, its description (or, if it has none, the help
line its parent lists) and a table of its arguments with their defaults and help. Nothing about
the options is written here by hand, so the page follows the parsers; ``tests/test_docs.py``
fails when the committed page differs from what this module generates.
"""

from __future__ import annotations

import argparse
import sys

__all__ = ["cli_reference", "commands", "usage", "main"]

#: Width of the usage lines (deterministic, unlike argparse's terminal-dependent one).
USAGE_WIDTH = 96

_HEADER = """\
# Command-line reference

Generated from the parsers by `python -m drake_hoop.app.clidoc --out docs/cli.md` (`make docs`);
do not edit by hand. `drake-hoop COMMAND --help` prints the same.

Every error is one line on stderr, `drake-hoop COMMAND: error: ...`, naming the bad value and
what is allowed. Exit codes: 0 the run completed and its files are written; 2 bad input (an
argument out of its range, a value the library rejects, an `--out` that cannot be written);
1 valid input but the run failed (no feasible plan, a diverging simulation, a run stopped by its
budget, a replay that could not be written); 130 interrupted.

Output folders: every file goes to a temporary file in the same folder and is renamed over the old
one only when complete, so a failed or interrupted run leaves the previous results whole (a
campaign's `trials.csv` is appended trial by trial so that a rerun resumes, and rewritten whole at
the end). A run writes only its own files, plus a Meshcat replay `<name>.html` beside each record
`<name>.npz` it wrote; other files in the folder are neither read nor replaced. JSON files hold
`null` for non-finite numbers, and reruns with the same arguments write the same bytes (apart from
the demo page's time stamp and wall times).
"""


def _subparsers_action(parser: argparse.ArgumentParser):
    """The parser's subcommand action, or None."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return action
    return None


def commands(parser: argparse.ArgumentParser, summary: str = ""):
    """Every command below ``parser``, depth first, in the order ``--help`` lists them.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The top of the tree (`drake_hoop.app.cli.build_parser`).
    summary : str
        The help line the parent lists for ``parser``.

    Returns
    -------
    list of (argparse.ArgumentParser, str)
        Each parser with its summary line, ``parser`` itself first.
    """
    found = [(parser, summary)]
    sub = _subparsers_action(parser)
    if sub is not None:
        helps = {choice.dest: choice.help or "" for choice in sub._choices_actions}
        for name, child in sub.choices.items():
            if name in helps:  # aliases have no help line of their own: listed once
                found.extend(commands(child, _expand(helps[name], {"prog": child.prog})))
    return found


def _expand(text: str, params: dict) -> str:
    """``text`` with argparse's ``%(name)s`` fields filled in and ``%%`` as ``%``."""
    try:
        return text % params
    except (KeyError, TypeError, ValueError):
        return text


def _help(action: argparse.Action, prog: str) -> str:
    """An argument's help as ``--help`` prints it (``%(default)s`` and the like filled in)."""
    params = {k: v for k, v in vars(action).items() if v is not argparse.SUPPRESS}
    params["prog"] = prog
    if params.get("choices") is not None:
        params["choices"] = ", ".join(map(str, params["choices"]))
    return " ".join(_expand(action.help or "", params).split())


def _metavar(action: argparse.Action) -> str:
    """The argument's value as usage shows it: its metavar, its choices or its name."""
    if action.metavar is not None:
        return action.metavar if isinstance(action.metavar, str) else " ".join(action.metavar)
    if action.choices is not None:
        return "{" + ",".join(map(str, action.choices)) + "}"
    return action.dest if not action.option_strings else action.dest.upper()


def _invocation(action: argparse.Action) -> str:
    """How the argument is written: ``--name VALUE``, ``-h, --help`` or ``{a,b}``."""
    if not action.option_strings:
        return _metavar(action)
    names = ", ".join(action.option_strings)
    return names if action.nargs == 0 else f"{names} {_metavar(action)}"


def usage(parser: argparse.ArgumentParser, width: int = USAGE_WIDTH) -> str:
    """The command's usage line, wrapped at ``width`` with continuation lines indented.

    Parameters
    ----------
    parser : argparse.ArgumentParser
    width : int
        Longest line.
    """
    parts = [parser.prog]
    for action in parser._actions:
        if action.help is argparse.SUPPRESS:
            continue
        if isinstance(action, argparse._SubParsersAction):
            parts.append(f"{_metavar(action)} ...")
            continue
        text = action.option_strings[0] if action.option_strings else _metavar(action)
        if action.option_strings and action.nargs != 0:
            text += f" {_metavar(action)}"
        parts.append(text if not action.option_strings or action.required else f"[{text}]")
    # Lines break between arguments only, never inside one.
    lines = [parts[0]]
    for part in parts[1:]:
        if len(lines[-1]) + 1 + len(part) > width and lines[-1].strip() != "":
            lines.append("   ")
        lines[-1] += " " + part
    return "\n".join(lines)


def _cell(text: str) -> str:
    """``text`` safe inside a Markdown table cell."""
    return text.replace("|", "\\|")


def _default(action: argparse.Action) -> str:
    """The default as a table cell: empty for none, a flag's off state, a subcommand or a value
    whose text would not be the same in every run (an object's address)."""
    value = action.default
    if action.nargs == 0 or not isinstance(value, (str, int, float, tuple, list)):
        return ""
    return f"`{value}`"


def _section(parser: argparse.ArgumentParser, summary: str) -> list[str]:
    """The Markdown of one command: heading, description, usage and argument table."""
    lines = [f"## `{parser.prog}`", ""]
    description = " ".join((parser.description or summary).split())
    if description:
        lines += [description, ""]
    lines += ["```", usage(parser), "```", ""]
    rows = [a for a in parser._actions
            if a.help is not argparse.SUPPRESS and not isinstance(a, argparse._HelpAction)]
    sub = _subparsers_action(parser)
    if sub is not None:
        lines += ["| command | what it does |", "|---|---|"]
        lines += [f"| `{parser.prog} {c.dest}` | {_cell(_expand(c.help or '', {}))} |"
                  for c in sub._choices_actions]
        lines.append("")
        rows = [a for a in rows if a is not sub]
    if rows:
        lines += ["| argument | default | help |", "|---|---|---|"]
        lines += [f"| `{_cell(_invocation(a))}` | {_cell(_default(a))} | {_cell(_help(a, parser.prog))} |"
                  for a in rows]
        lines.append("")
    return lines


def cli_reference(parser: argparse.ArgumentParser | None = None) -> str:
    """The Markdown page of every command of ``parser``.

    Parameters
    ----------
    parser : argparse.ArgumentParser, optional
        `drake_hoop.app.cli.build_parser()` by default.

    Returns
    -------
    str
        The page, ending in one newline.
    """
    if parser is None:
        from .cli import build_parser

        parser = build_parser()
    lines = [_HEADER]
    for command, summary in commands(parser):
        lines += _section(command, summary)
    return "\n".join(lines).rstrip("\n") + "\n"


def main(argv=None) -> int:
    """``python -m drake_hoop.app.clidoc [--out PATH]``: write the page (stdout by default)."""
    from .cli import OnelineParser
    from .io import write_text

    parser = OnelineParser(prog="python -m drake_hoop.app.clidoc",
                           description="Write the command-line reference page.")
    parser.add_argument("--out", default=None, help="the page to write (stdout by default)")
    args = parser.parse_args(argv)
    page = cli_reference()
    if args.out is None:
        sys.stdout.write(page)
    else:
        print(f"wrote {write_text(args.out, page)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
