"""A griffe extension: the reStructuredText of vlmnav's docstrings, read as Markdown.

vlmnav's docstrings are numpydoc with Sphinx roles (``:func:`name```, ``:class:`~a.B```)
and doctest examples. mkdocstrings reads docstrings as Markdown, where a role would show
as its raw text and a doctest as a block quote. This extension rewrites, in the text
that mkdocstrings renders (never in the source, whose doctests the tests run):

* a role into a link to the object's API entry (``~`` keeps only the last name), or
  plain code when that object has no entry in the reference;
* a run of doctest lines (``>>>``, ``...`` and the output below them) into a fenced
  ``pycon`` block;
* a paragraph that ends in ``::`` (a reStructuredText literal block follows) into one
  that ends in ``:``; the indented block after it is a Markdown code block already.
"""

from __future__ import annotations

import html
import re

import griffe

ROLE = re.compile(r":(?:py:)?(?:func|class|meth|attr|mod|data|exc|obj|const):`(~?)([^`]+)`")


def _target(obj: griffe.Object, name: str) -> str | None:
    """The full path of ``name`` as written in ``obj``'s docstring, if griffe can tell."""
    name = name.lstrip(".")
    if name.startswith("vlmnav."):
        return name
    head, _, rest = name.partition(".")
    for scope in (obj, *_parents(obj)):
        try:
            full = scope.resolve(head)
        except (griffe.NameResolutionError, AttributeError, ValueError):
            continue
        return f"{full}.{rest}" if rest else full
    return None


def _parents(obj: griffe.Object):
    while obj.parent is not None:
        obj = obj.parent
        yield obj


def _role(obj: griffe.Object, match: re.Match) -> str:
    tilde, name = match.group(1), match.group(2).strip()
    title = name.rsplit(".", 1)[-1] if tilde else name.lstrip(".")
    code = f"<code>{html.escape(title)}</code>"
    target = _target(obj, name)
    if target is None:
        return code
    # optional: an object the reference does not render stays plain code, with no warning
    return f'<autoref identifier="{html.escape(target)}" optional>{code}</autoref>'


def _fence_doctests(text: str) -> str:
    out: list[str] = []
    lines = text.split("\n")
    i = 0
    while i < len(lines):
        line = lines[i]
        stripped = line.lstrip()
        if stripped.startswith(">>>"):
            indent = line[: len(line) - len(stripped)]
            out.append(f"{indent}```pycon")
            while i < len(lines) and lines[i].strip():
                out.append(lines[i])
                i += 1
            out.append(f"{indent}```")
            continue
        out.append(line)
        i += 1
    return "\n".join(out)


def markdown_of(obj: griffe.Object, text: str) -> str:
    """``text``, a docstring of ``obj``, with its reStructuredText turned into Markdown."""
    # roles first, outside doctest lines, whose code must stay as written
    parts = []
    for line in text.split("\n"):
        if line.lstrip().startswith((">>>", "...")):
            parts.append(line)
        else:
            parts.append(ROLE.sub(lambda m: _role(obj, m), line))
    text = "\n".join(parts)
    text = re.sub(r"(\S)::\n", r"\1:\n", text)
    return _fence_doctests(text)


class RstToMarkdown(griffe.Extension):
    """Rewrites every docstring of the loaded package once it is fully loaded."""

    def on_package(self, *, pkg: griffe.Module, **kwargs) -> None:
        for obj in _walk(pkg):
            if obj.docstring is not None:
                obj.docstring.value = markdown_of(obj, obj.docstring.value)


def _walk(obj: griffe.Object):
    yield obj
    for member in obj.members.values():
        if member.is_alias:
            continue
        yield from _walk(member)
