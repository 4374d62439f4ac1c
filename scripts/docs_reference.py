"""The documentation's reference pages, generated from the code so that they cannot drift:

- ``reference/cli.md`` from the argparse parser (``commands.cli.build_parser()``): every
  sub-command, every flag, its help and its default;
- ``reference/scenario-fields.md`` from the pydantic schema (``Scenario.model_json_schema()``):
  every model of a scenario file, every field, its type, default, range and description.

``mkdocs build`` runs :mod:`docs_pages` (mkdocs-gen-files), which writes these pages into the
build in memory, never into the tree. The tests call the same functions. To look at a page
without a build::

    .venv/bin/python scripts/docs_reference.py cli
    .venv/bin/python scripts/docs_reference.py scenario
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Iterator
from typing import Any

from formation_playground import Scenario
from formation_playground.commands.cli import build_parser

CLI_PAGE = "reference/cli.md"
SCENARIO_PAGE = "reference/scenario-fields.md"


def cell(text: object) -> str:
    """Text that stays in one cell of a markdown table."""
    return str(text).replace("|", "\\|").replace("\n", " ").strip()


def number(x: float | int) -> str:
    """A bound or default as people write it: 1e-06 as 1e-6, 100000.0 as 1e5, 0.3 as 0.3."""
    if isinstance(x, bool):
        return str(x).lower()
    if x == 0 or 1e-3 <= abs(x) < 1e4:
        return f"{x:g}"
    if isinstance(x, int) and x % 1000:
        return str(x)
    for digits in range(6):
        text = f"{x:.{digits}e}"
        if abs(float(text) - x) <= 1e-9 * abs(x):
            break
    mantissa, exponent = text.split("e")
    return f"{mantissa}e{int(exponent)}"


# ---- the CLI ------------------------------------------------------------------------------------
def subcommands(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    """Every sub-command's parser, by name."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def documented(action: argparse.Action) -> bool:
    """The arguments the page lists: every one but --help and the hidden ones."""
    return action.help != argparse.SUPPRESS and not isinstance(action, argparse._HelpAction)


def argument_name(action: argparse.Action) -> str:
    if action.option_strings:
        names = ", ".join(f"`{s}`" for s in action.option_strings)
        takes_value = action.nargs != 0
        if takes_value:
            metavar = action.metavar or action.dest.upper()
            names += f" *{metavar}*"
        return names
    return f"`{action.metavar or action.dest}`"


def argument_help(parser: argparse.ArgumentParser, action: argparse.Action) -> str:
    text = parser._get_formatter()._expand_help(action) if action.help else ""
    extra = []
    if action.choices and not isinstance(action, argparse._SubParsersAction):
        extra.append("one of " + ", ".join(f"`{c}`" for c in action.choices))
    if action.nargs in ("+", "*"):
        extra.append("one or more" if action.nargs == "+" else "any number")
    if action.required and action.option_strings:
        extra.append("required")
    default = action.default
    if (
        default not in (None, False, argparse.SUPPRESS)
        and action.nargs != 0
        and "default" not in text
    ):
        extra.append(f"default `{default}`")
    if extra:
        text = f"{text} ({'; '.join(extra)})" if text else "; ".join(extra)
    return cell(text)


#: The usage lines are wrapped at this width, whatever the terminal that builds the docs.
USAGE_WIDTH = 88


def usage(parser: argparse.ArgumentParser) -> str:
    formatter = parser.formatter_class(prog=parser.prog, width=USAGE_WIDTH)
    formatter.add_usage(parser.usage, parser._actions, parser._mutually_exclusive_groups)
    return formatter.format_help().strip()


def cli_page() -> str:
    parser = build_parser()
    lines = [
        "# CLI reference",
        "",
        "Generated at build time from the command's own parser "
        "(`formation_playground.commands.cli.build_parser()`): every command, every flag and "
        "its help, as `formation-playground COMMAND --help` prints them.",
        "",
        "```text",
        usage(parser),
        "```",
        "",
        cell(parser.description),
        "",
        "`--debug` (before or after the command) shows the traceback of an internal error; "
        "every command takes `--help`.",
        "",
        "| command | what it does |",
        "|---|---|",
    ]
    commands = subcommands(parser)
    for name, sub in commands.items():
        lines.append(f"| [`{name}`](#{name}) | {cell(sub.description)} |")
    for name, sub in commands.items():
        lines += ["", f"## `{name}` {{#{name}}}", "", cell(sub.description), "", "```text"]
        lines += [usage(sub), "```"]
        for group in sub._action_groups:
            actions = [a for a in group._group_actions if documented(a)]
            if not actions:
                continue
            title = {"positional arguments": "Arguments", "options": "Options"}.get(
                group.title or "", (group.title or "").capitalize()
            )
            lines += ["", f"**{title}**", "", "| argument | meaning |", "|---|---|"]
            lines += [f"| {argument_name(a)} | {argument_help(sub, a)} |" for a in actions]
    return "\n".join(lines) + "\n"


def cli_names() -> dict[str, list[str]]:
    """Per sub-command, the flags and positional names the page must list."""
    out = {}
    for name, sub in subcommands(build_parser()).items():
        names = []
        for action in sub._actions:
            if documented(action):
                names += action.option_strings or [action.metavar or action.dest]
        out[name] = names
    return out


# ---- the scenario schema ------------------------------------------------------------------------
def schema() -> dict[str, Any]:
    return Scenario.model_json_schema()


def ref_name(ref: str) -> str:
    return ref.rsplit("/", 1)[-1]


def anchor(model: str) -> str:
    return f"model-{model.lower()}"


def type_text(s: dict[str, Any]) -> str:
    """A schema's type in words, with links to the models it refers to."""
    if "$ref" in s:
        name = ref_name(s["$ref"])
        return f"[{name}](#{anchor(name)})"
    for key in ("oneOf", "anyOf"):
        if key in s:
            kinds = [type_text(sub) for sub in s[key]]
            return " or ".join(dict.fromkeys(kinds))
    if "const" in s:
        return f"`{json.dumps(s['const'])}`"
    if "enum" in s:
        return "one of " + ", ".join(f"`{json.dumps(v)}`" for v in s["enum"])
    kind = s.get("type")
    if kind == "array":
        if "prefixItems" in s:
            items = [type_text(item) for item in s["prefixItems"]]
            if len(set(items)) == 1:
                inner = items[0]
                if inner.startswith("3 "):  # a tuple of 3-tuples: a matrix
                    return f"3×{inner}"
                return f"{len(items)} {plural(inner)}"
            return "[" + ", ".join(items) + "]"
        return "list of " + plural(type_text(s.get("items", {})))
    if kind == "null":
        return "null"
    return {"number": "number", "integer": "integer", "string": "text", "boolean": "true/false",
            "object": "object"}.get(kind, kind or "any")  # fmt: skip


def plural(text: str) -> str:
    if text in ("number", "integer"):
        return text + "s"
    return text


def bounds(s: dict[str, Any]) -> list[str]:
    """The constraints of one schema (not of its members), in words."""
    out = []
    lo = s.get("minimum", s.get("exclusiveMinimum"))
    hi = s.get("maximum", s.get("exclusiveMaximum"))
    left = "(" if "exclusiveMinimum" in s else "["
    right = ")" if "exclusiveMaximum" in s else "]"
    if lo is not None and hi is not None:
        out.append(f"in {left}{number(lo)}, {number(hi)}{right}")
    elif lo is not None:
        out.append(f"{'>' if left == '(' else '≥'} {number(lo)}")
    elif hi is not None:
        out.append(f"{'<' if right == ')' else '≤'} {number(hi)}")
    if "minLength" in s and "maxLength" in s:
        out.append(f"{s['minLength']} to {s['maxLength']} characters")
    elif "maxLength" in s:
        out.append(f"at most {s['maxLength']} characters")
    if s.get("type") == "array" and "prefixItems" not in s:
        if "minItems" in s and "maxItems" in s:
            out.append(f"{s['minItems']} to {number(s['maxItems'])} items")
        elif "minItems" in s:
            out.append(f"at least {s['minItems']} item{'s' if s['minItems'] > 1 else ''}")
        elif "maxItems" in s:
            out.append(f"at most {number(s['maxItems'])} items")
    return out


def range_text(s: dict[str, Any]) -> str:
    """Every constraint of a field: its own, its members' (a number or null), and those of
    the numbers inside it (a vector's, a matrix's, an edge list's)."""
    parts: list[str] = []
    for own in constraints(s):
        if own not in parts:
            parts.append(own)
    entries: list[str] = []
    for member in members(s):
        for inner in scalar_bounds(member):
            if inner not in entries:
                entries.append(inner)
    parts += [f"each entry {p}" for p in entries]
    return "; ".join(parts)


def members(s: dict[str, Any]) -> list[dict[str, Any]]:
    """The branches of a union (itself if it is none), models and null left out."""
    out = []
    for sub in s.get("anyOf", s.get("oneOf", [s])):
        if "$ref" not in sub and sub.get("type") != "null":
            out.append(sub)
    return out


def constraints(s: dict[str, Any]) -> list[str]:
    """The bounds of the field itself and of its union's members (not of the entries)."""
    return [text for member in members(s) for text in bounds(member)]


def scalar_bounds(s: dict[str, Any]) -> list[str]:
    """The bounds of the numbers inside an array (nested arrays included)."""
    if s.get("type") != "array":
        return []
    inner = s.get("prefixItems") or [s.get("items", {})]
    out: list[str] = []
    for item in inner:
        texts = scalar_bounds(item) if item.get("type") == "array" else bounds(item)
        out += [t for t in texts if t not in out]
    return out


def default_text(name: str, s: dict[str, Any], required: bool) -> str:
    if required:
        return "required"
    if "default" not in s:
        return "[]" if s.get("type") == "array" else ""
    value = s["default"]
    if isinstance(value, dict):
        return "its fields' defaults"
    text = json.dumps(value)
    if isinstance(value, int | float) and not isinstance(value, bool):
        text = number(value)
    return f"`{text}`"


def models_in_order(root: dict[str, Any]) -> Iterator[tuple[str, dict[str, Any], list[str]]]:
    """(name, schema, where it appears) for the root model and every model it refers to,
    breadth first in field order; "where" is each field path that holds it."""
    defs = root.get("$defs", {})
    where: dict[str, list[str]] = {root["title"]: []}
    order = [root["title"]]
    queue = [(root["title"], root, "")]
    while queue:
        _, model, prefix = queue.pop(0)
        for field, s in model.get("properties", {}).items():
            path = f"{prefix}{field}"
            for ref, suffix in refs(s):
                name = ref_name(ref)
                if name not in where:
                    where[name] = []
                    order.append(name)
                    queue.append((name, defs[name], f"{path}{suffix}."))
                if f"{path}{suffix}" not in where[name]:
                    where[name].append(f"{path}{suffix}")
    for name in order:
        yield name, (root if name == root["title"] else defs[name]), where[name]


def refs(s: dict[str, Any]) -> Iterator[tuple[str, str]]:
    """The models a field refers to, each with the path suffix to reach it ("[]" for a list)."""
    if "$ref" in s:
        yield s["$ref"], ""
    for key in ("anyOf", "oneOf"):
        for sub in s.get(key, []):
            yield from refs(sub)
    if "items" in s and isinstance(s["items"], dict):
        for ref, suffix in refs(s["items"]):
            yield ref, "[]" + suffix


def scenario_page() -> str:
    root = schema()
    lines = [
        "# Scenario file reference",
        "",
        "Generated at build time from the pydantic models of scenario files "
        "(`formation_playground.Scenario.model_json_schema()`, the schema "
        "`formation-playground schema` prints): every model, every field, its type, default, "
        "range and description. Units are SI (m, s, kg, N, rad); positions and velocities are "
        "inertial NED (z points down). A file with a field that is not listed here is refused.",
        "",
        "How to write a file, with examples: [Scenario files](../scenarios.md).",
        "",
        "| model | where it appears |",
        "|---|---|",
    ]
    models = list(models_in_order(root))
    for name, _, where in models:
        places = ", ".join(f"`{p}`" for p in where) or "the file itself"
        lines.append(f"| [{name}](#{anchor(name)}) | {places} |")
    for name, model, where in models:
        lines += ["", f"## {name} {{#{anchor(name)}}}", ""]
        if where:
            lines += ["In " + ", ".join(f"`{p}`" for p in where) + ".", ""]
        if model.get("description"):
            lines += [cell(model["description"]), ""]
        lines += ["| field | type | default | range | description |", "|---|---|---|---|---|"]
        required = set(model.get("required", []))
        for field, s in model.get("properties", {}).items():
            lines.append(
                f"| `{field}` | {cell(type_text(s))} | "
                f"{cell(default_text(field, s, field in required))} | {cell(range_text(s))} | "
                f"{cell(s.get('description', ''))} |"
            )
    return "\n".join(lines) + "\n"


def scenario_fields() -> dict[str, list[str]]:
    """Per model of the schema (nested ones included), the fields the page must list."""
    return {name: list(model.get("properties", {})) for name, model, _ in models_in_order(schema())}


PAGES = {CLI_PAGE: cli_page, SCENARIO_PAGE: scenario_page}


def main() -> None:
    which = sys.argv[1] if len(sys.argv) > 1 else ""
    pages = {"cli": cli_page, "scenario": scenario_page}
    if which not in pages:
        raise SystemExit("usage: docs_reference.py cli|scenario")
    print(pages[which](), end="")


if __name__ == "__main__":
    main()
