"""MkDocs hooks: the pages that list settings and command-line options read them from
the installed package, so that they cannot drift from the code.

``<!-- settings-reference -->`` in a page becomes one table per settings section (key,
default, meaning), from :class:`vlmnav.settings.Settings`; ``<!-- cli-help COMMAND -->``
becomes the ``--help`` text of ``vlmnav COMMAND``; ``<!-- developer-prompt -->`` the
developer prompt sent with the image format, and ``<!-- user-message-example -->`` the
user message of the decision the front page shows.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import re

CLI_HELP = re.compile(r"<!-- cli-help (\w+(?: \w+)?) -->")


def settings_reference() -> str:
    from vlmnav.settings import Settings

    out: list[str] = []
    for name, field in Settings.model_fields.items():
        section = field.annotation
        doc = " ".join((section.__doc__ or "").split("\n\n")[0].split())
        out += [f"### `{name}`", "", doc, "", "| key | default | meaning |", "|---|---|---|"]
        for key, sub in section.model_fields.items():
            default = sub.get_default(call_default_factory=True)
            text = " ".join((sub.description or "–").split()).replace("|", "\\|")
            out.append(f"| `{name}.{key}` | `{_yaml_value(default)}` | {text} |")
        out.append("")
    return "\n".join(out)


def _yaml_value(value) -> str:
    import yaml

    text = yaml.safe_dump(value, default_flow_style=True, width=10_000).strip()
    text = text.removesuffix("...").strip()
    return text.replace("|", "\\|")


def cli_help(command: str) -> str:
    from vlmnav.cli.main import build_parser

    sub = build_parser()
    for word in command.split():  # "ros node": a command's own sub-command
        sub = next(a for a in sub._actions if isinstance(a, argparse._SubParsersAction)).choices[word]
    old = os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = "100"
    try:
        buf = io.StringIO()
        with contextlib.redirect_stdout(buf):
            sub.print_help()
    finally:
        if old is None:
            os.environ.pop("COLUMNS", None)
        else:
            os.environ["COLUMNS"] = old
    return "```text\n" + buf.getvalue().rstrip() + "\n```"


def developer_prompt() -> str:
    from vlmnav.scoring.prompt import developer_prompt as prompt

    return "```markdown\n" + prompt("image").rstrip() + "\n```"


def user_message_example() -> str:
    from vlmnav.maps import load_map
    from vlmnav.maps.visibility import observe_2d
    from vlmnav.planner import Planner
    from vlmnav.scoring.prompt import build_prompt

    seen = observe_2d(load_map("willow-2d"), (30.0, 10.0), range_m=10)
    view = Planner().view(seen, (30.0, 10.0), (36.0, 42.0))
    return "```markdown\n" + build_prompt(view, "image").user_text.rstrip() + "\n```"


BLOCKS = {
    "<!-- settings-reference -->": settings_reference,
    "<!-- developer-prompt -->": developer_prompt,
    "<!-- user-message-example -->": user_message_example,
}


def on_page_markdown(markdown: str, **kwargs) -> str:
    for marker, make in BLOCKS.items():
        if marker in markdown:
            markdown = markdown.replace(marker, make())
    return CLI_HELP.sub(lambda m: cli_help(m.group(1)), markdown)
