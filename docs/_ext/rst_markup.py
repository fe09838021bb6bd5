"""Griffe extension for the API reference: efuzzy's reST-flavoured docstrings as Markdown.

The docstrings are numpy style, read by humans in a terminal (``help()``) and by mkdocstrings
here. On load, this extension rewrites what would otherwise show up verbatim:

* cross-reference roles, ``:class:`~efuzzy.plant.Plant``` -> a link titled ``Plant`` (with
  ``~``, the last component; otherwise the target as written). Targets are resolved in the
  docstring's scope (``:meth:`step``` in a class, ``:mod:`._models``` relative to the
  package). A documented public efuzzy target must resolve on the site (a broken or
  misspelt one fails the strict build); a private, undocumented or external one links when
  the site documents it and is plain code otherwise;
* math: ``:math:`x^T P x``` and ``$...$`` -> inline math, a ``.. math::`` block -> display
  math (rendered by the site's KaTeX);
* a paragraph ending in ``::`` before a literal block -> a single ``:`` (the indented block
  is already a Markdown code block).

After the package is loaded, every Parameters table takes each parameter's type and default
from the signature, one by one (griffe gives an entry listing several names the first name's
annotation and default for all of them). A type written in the docstring that says more than
the annotation (``{"all", "diagonal"}``, ``float > 0``) opens the description instead; in a
one-line entry (``name : what it is``) it is the description.
"""

from __future__ import annotations

import re
import textwrap
from collections.abc import Iterator
from html import escape
from typing import Any

import griffe

ROLE = re.compile(r":(?:py:)?(?P<role>[a-z]+):`(?P<tilde>~?)(?P<target>[^`]+)`")
MATH_BLOCK = re.compile(
    r"^(?P<indent>[ \t]*)\.\. math::[ \t]*\n(?P<body>(?:[ \t]*\n|(?P=indent)[ \t]+\S.*\n?)+)", re.M
)
LITERAL = re.compile(r"(?<=\S)::$", re.M)
PARAMETER_KINDS = (griffe.DocstringSectionKind.parameters,
                   griffe.DocstringSectionKind.other_parameters)


def _private(path: str) -> bool:
    return any(part.startswith("_") for part in path.split("."))


def _absolute(target: str, obj: griffe.Object | None) -> str:
    """``target`` as a full dotted path, resolved in the scope of ``obj`` where possible."""
    if obj is None:
        return target
    if target.startswith("."):
        module = obj if obj.is_module else obj.module
        package = module if module.is_init_module else module.parent
        rest = target[1:]
        while rest.startswith(".") and package.parent is not None:
            package, rest = package.parent, rest[1:]
        return f"{package.path}.{rest}" if rest else package.path
    head, _, tail = target.partition(".")
    try:
        path = obj.resolve(head)
    except (griffe.NameResolutionError, griffe.AliasResolutionError, AttributeError):
        return target
    return f"{path}.{tail}" if tail else path


def _documented(identifier: str, obj: griffe.Object | None) -> bool:
    """Whether the site renders ``identifier``: it has a docstring (or does not exist, so that
    a misspelt target fails the strict build instead of passing as plain code)."""
    if obj is None:
        return True
    try:
        return obj.modules_collection.get_member(identifier).docstring is not None
    except (KeyError, ValueError, griffe.AliasResolutionError, griffe.CyclicAliasError):
        return True


def _link(target: str, title: str, obj: griffe.Object | None) -> str:
    identifier = _absolute(target, obj)
    public = identifier.startswith("efuzzy") and not _private(identifier)
    if public and _documented(identifier, obj):
        return f"[`{title}`][{identifier}]"
    code = f"<code>{escape(title)}</code>"
    return f'<autoref identifier="{escape(identifier)}" optional>{code}</autoref>'


def _math_block(match: re.Match) -> str:
    """A ``.. math::`` directive as display math, one block per blank-line separated
    equation (as Sphinx reads it)."""
    indent = match["indent"]
    equations = re.split(r"\n[ \t]*\n", textwrap.dedent(match["body"]).strip("\n"))
    blocks = [f"$$\n{textwrap.dedent(eq).strip()}\n$$" for eq in equations]
    return textwrap.indent("\n\n".join(blocks), indent) + "\n\n"


def markdown(text: str, obj: griffe.Object | None = None) -> str:
    """The docstring ``text`` with reST roles, math and ``::`` markers turned into Markdown."""

    def role(match: re.Match) -> str:
        name, tilde, target = match["role"], match["tilde"], match["target"]
        if name == "math":
            return f"${target}$"
        title = target.rsplit(".", 1)[-1] if tilde else target
        return _link(target, title.lstrip("."), obj)

    text = MATH_BLOCK.sub(_math_block, text)
    return LITERAL.sub(":", ROLE.sub(role, text))


def _written_type(docstring: str, name: str) -> str | None:
    """The type written for ``name`` in a numpy Parameters entry (``name : type``), if any."""
    names = r"(?:[\w*]+\s*,\s*)*"
    entry = rf"^[ \t]*{names}{re.escape(name)}(?:\s*,\s*[\w*]+)*[ \t]+:[ \t]*(.+?)[ \t]*$"
    match = re.search(entry, docstring, re.M)
    if match is None:
        return None
    written = re.sub(r",\s*(?:optional|default\b.*)$", "", match[1])
    return written or None


def _normal(annotation: Any) -> str:
    """An annotation or a written type without spaces and without its "or None" part."""
    text = re.sub(r"\s+or\s+None\b", "", str(annotation))
    return re.sub(r"\s+", "", text).replace("|None", "")


def signature_parameters(obj: griffe.Object) -> None:
    """Give every entry of ``obj``'s Parameters sections its own type and default."""
    try:
        params = obj.parameters
    except AttributeError:
        return
    for section in obj.docstring.parsed:
        if section.kind not in PARAMETER_KINDS:
            continue
        for entry in section.value:
            if entry.name not in params:
                continue
            signature = params[entry.name]
            entry.value = signature.default
            if signature.annotation is None or str(signature.annotation) == "Any":
                continue
            entry.annotation = signature.annotation
            written = _written_type(obj.docstring.value, entry.name)
            if written is None or _normal(written) == _normal(signature.annotation):
                continue
            if entry.description:
                entry.description = f"`{written}` — {entry.description}"
            else:  # a one-line entry, "name : what it is": the text is the description
                entry.description = written


def inherited_parameters(cls: griffe.Class) -> None:
    """Complete a class's Parameters table with the entries its bases document for the
    parameters it does not describe itself, in the signature's order (a subclass documents
    only what it adds; the shared parameters are described once, on the base)."""
    try:
        params = [p.name for p in cls.parameters if p.name not in ("self", "cls")]
    except AttributeError:
        return
    sections = [sec for sec in cls.docstring.parsed if sec.kind in PARAMETER_KINDS]
    own = {entry.name: entry for sec in sections for entry in sec.value}
    missing = [name for name in params if name not in own]
    if not missing:
        return
    inherited: dict[str, griffe.DocstringParameter] = {}
    for base in cls.mro():
        if base.docstring is None:
            continue
        for sec in base.docstring.parsed:
            if sec.kind in PARAMETER_KINDS:
                for entry in sec.value:
                    inherited.setdefault(entry.name, entry)
    found = [name for name in missing if name in inherited]
    if not found:
        return
    elsewhere = {entry.name for sec in sections[1:] for entry in sec.value}
    entries = []
    for name in params:
        if name in elsewhere:
            continue
        if name in own:
            entries.append(own[name])
        elif name in inherited:
            base = inherited[name]
            signature = cls.parameters[name]
            entries.append(griffe.DocstringParameter(
                name, annotation=signature.annotation or base.annotation,
                description=base.description, value=signature.default))
    if sections:
        sections[0].value = entries
    else:
        cls.docstring.parsed.append(griffe.DocstringSectionParameters(entries))


class RstMarkup(griffe.Extension):
    """Rewrite every docstring of a loaded package with :func:`markdown`, give its
    Parameters tables the signature's types and defaults (:func:`signature_parameters`),
    then complete each class's table with what its bases document
    (:func:`inherited_parameters`)."""

    def on_package(self, *, pkg: griffe.Module, **kwargs: Any) -> None:
        objects = [obj for obj in _walk(pkg) if obj.docstring is not None]
        for obj in objects:
            obj.docstring.value = markdown(obj.docstring.value, obj)
        parsed = [obj for obj in objects if obj.docstring.parser is not None]
        for obj in parsed:
            signature_parameters(obj)
        for obj in parsed:
            if obj.is_class:
                inherited_parameters(obj)


def _walk(obj: griffe.Object) -> Iterator[griffe.Object]:
    yield obj
    for member in obj.members.values():
        if not member.is_alias:
            yield from _walk(member)
