"""MkDocs hook: the command-line reference, generated from lyapcert's argparse parsers.

A page holding the marker ``<!-- lyapcert-cli-reference -->`` gets, in its place, every
command of ``lyapcert`` (:func:`lyapcert.cli.build_parser`, the parser ``lyapcert`` itself
runs), each with its summary, description, usage, every argument and option with its help as
``--help`` prints it (defaults included), and its epilog. The page therefore cannot drift from
the code: a renamed option is renamed here at the next build. The parsers are built once per
build (building them imports the sub-commands, and with them torch and CasADi).
"""

from __future__ import annotations

import argparse
import html
import logging

MARKER = "<!-- lyapcert-cli-reference -->"
log = logging.getLogger("mkdocs.hooks.cli_reference")
_cache: dict[str, str] = {}


def _subcommands(parser: argparse.ArgumentParser) -> list[tuple[str, str, argparse.ArgumentParser]]:
    """(name, one-line help, parser) of each sub-command of ``parser``, in the order --help lists them."""
    out = []
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            helps = {a.dest: a.help or "" for a in action._choices_actions}
            out += [(name, helps.get(name, ""), sub) for name, sub in action.choices.items()]
    return out


def _help_text(parser: argparse.ArgumentParser, action: argparse.Action) -> str:
    """The help of ``action`` exactly as ``--help`` prints it (``%(default)s`` expanded, and
    ``(default: X)`` appended where lyapcert's formatter appends it)."""
    formatter = parser._get_formatter()
    return formatter._expand_help(action) if action.help else ""


def _invocation(parser: argparse.ArgumentParser, action: argparse.Action) -> str:
    return parser._get_formatter()._format_action_invocation(action)


def _command_markdown(name: str, summary: str, parser: argparse.ArgumentParser) -> str:
    parts = [f"## `{name}`", ""]
    if summary:
        parts += [f"*{html.escape(summary)}*", ""]
    if parser.description:
        parts += [html.escape(parser.description), ""]
    parts += ["```text", parser.format_usage().strip(), "```", ""]
    for group in parser._action_groups:
        actions = [a for a in group._group_actions if a.help is not argparse.SUPPRESS]
        if not actions:
            continue
        parts += [f"**{html.escape(group.title or 'arguments')}**", "", '<dl class="lyapcert-cli">']
        for action in actions:
            parts.append(f"<dt><code>{html.escape(_invocation(parser, action))}</code></dt>")
            parts.append(f"<dd>{html.escape(_help_text(parser, action))}</dd>")
        parts += ["</dl>", ""]
    if parser.epilog:
        parts += ["```text", parser.epilog.rstrip(), "```", ""]
    return "\n".join(parts)


def reference_markdown() -> str:
    """The whole reference: ``lyapcert``'s own usage, then one section per sub-command."""
    if "text" not in _cache:
        from lyapcert.cli import build_parser

        parser = build_parser()
        commands = _subcommands(parser)
        if not commands:
            raise RuntimeError("lyapcert.cli.build_parser() has no sub-commands: the CLI reference would be empty")
        parts = ["```text", parser.format_usage().strip(), "```", ""]
        parts += ["| command | what it does |", "|---|---|"]
        parts += [f"| [`lyapcert {n}`](#lyapcert-{n}) | {html.escape(s).replace('|', '&#124;')} |" for n, s, _ in commands]
        parts.append("")
        for name, summary, sub in commands:
            parts.append(_command_markdown(f"lyapcert {name}", summary, sub))
            for subname, subsummary, subsub in _subcommands(sub):  # nested sub-commands, if any
                parts.append(_command_markdown(f"lyapcert {name} {subname}", subsummary, subsub))
        _cache["text"] = "\n".join(parts)
    return _cache["text"]


def on_page_markdown(markdown: str, page, config, files) -> str:
    if MARKER not in markdown:
        return markdown
    return markdown.replace(MARKER, reference_markdown())


def on_pre_build(config) -> None:  # a fresh reference on every rebuild of `mkdocs serve`
    _cache.clear()
