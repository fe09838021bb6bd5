"""The documentation site: it builds in strict mode, its API tables follow the signatures, its
math is rendered by a KaTeX shipped with it, and nothing is loaded from the network.

The site is built once for the module (``mkdocs build --strict``, ~10-30 s).
"""

from __future__ import annotations

import ast
import html
import inspect
import re
import subprocess
import sys
from pathlib import Path

import pytest

from efuzzy.designers.feng_relaxed import FengRelaxed
from efuzzy.designers.fuzzy_lyapunov import FuzzyLyapunov

ROOT = Path(__file__).resolve().parents[1]
TAG = re.compile(r"<[^>]+>")


@pytest.fixture(scope="module")
def build(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    """The built site and the build's log."""
    out = tmp_path_factory.mktemp("docs") / "site"
    run = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "-d", str(out)],
        cwd=ROOT, capture_output=True, text=True, timeout=600,
    )
    assert run.returncode == 0, run.stdout + run.stderr
    return out, run.stdout + run.stderr


@pytest.fixture(scope="module")
def site(build: tuple[Path, str]) -> Path:
    return build[0]


def _text(fragment: str) -> str:
    return " ".join(html.unescape(TAG.sub(" ", fragment)).split())


def _parameter_rows(page: str, object_id: str) -> dict[str, tuple[str, str, str]]:
    """``name -> (type, description, default)`` of the first Parameters table after the heading
    of ``object_id``."""
    start = page.index(f'id="{object_id}"')
    table = page[page.index("<table>", start):page.index("</table>", start)]
    assert re.findall(r"<th>(.*?)</th>", table) == ["Name", "Type", "Description", "Default"]
    rows = {}
    for row in re.findall(r'<tr class="doc-section-item">(.*?)</tr>', table, re.S):
        name, annotation, description, default = (
            _text(cell) for cell in re.findall(r"<td>(.*?)</td>", row, re.S)
        )
        rows[name] = (annotation, description, default)
    return rows


def test_site_builds_with_every_page_in_the_nav(build):
    site, log = build
    assert "not included in the \"nav\"" not in log
    for page in ("paper-notes", "equations", "performance", "reliability", "architecture"):
        assert (site / page / "index.html").exists(), page
    assert not (site / "notes" / "performance").exists()
    assert not (site / "notes" / "reliability").exists()


def test_parameter_table_has_each_parameters_own_type_and_default(site):
    page = (site / "api" / "designers" / "index.html").read_text()
    rows = _parameter_rows(page, "efuzzy.designers.fuzzy_lyapunov.FuzzyLyapunov")
    signature = inspect.signature(FuzzyLyapunov).parameters
    assert list(rows) == list(signature)
    for name, parameter in signature.items():
        annotation, description, default = rows[name]
        expected = parameter.annotation
        if not isinstance(expected, str):
            expected = inspect.formatannotation(expected)
        assert annotation == expected, name
        assert ast.literal_eval(default) == parameter.default, name
        assert type(ast.literal_eval(default)) is type(parameter.default), name
        assert description and "As for every LMI designer" not in description, name
    descriptions = [description for _, description, _ in rows.values()]
    assert len(set(descriptions)) == len(descriptions)


def test_a_designer_that_adds_no_parameter_shows_the_bases_table(site):
    """FengRelaxed documents none of its parameters: its table is LMIDesigner's, with its
    own signature's types and defaults."""
    page = (site / "api" / "designers" / "index.html").read_text()
    rows = _parameter_rows(page, "efuzzy.designers.feng_relaxed.FengRelaxed")
    base = _parameter_rows(page, "efuzzy.designers.LMIDesigner")
    signature = inspect.signature(FengRelaxed).parameters
    assert list(rows) == list(signature) == list(base)
    for name, parameter in signature.items():
        assert rows[name][1] == base[name][1], name
        assert ast.literal_eval(rows[name][2]) == parameter.default, name


def test_equations_are_math_typeset_by_the_shipped_katex(site):
    page = (site / "equations" / "index.html").read_text()
    # pymdownx.arithmatex (generic) leaves the LaTeX in math elements for KaTeX to typeset.
    inline = re.findall(r'<span class="arithmatex">\\\((.*?)\\\)</span>', page, re.S)
    assert any(r"\begin{bmatrix} -X^i &amp; X^i A^{iT}" in tex for tex in inline)
    scripts = re.findall(r'<script src="([^"]+)"', page)
    styles = re.findall(r'<link rel="stylesheet" href="([^"]+)"', page)
    assert "../assets/katex/katex.min.js" in scripts
    assert "../assets/javascripts/katex-init.js" in scripts
    assert "../assets/katex/katex.min.css" in styles
    katex = site / "assets" / "katex"
    assert (katex / "katex.min.js").stat().st_size > 100_000
    fonts = re.findall(r"url\((fonts/[^)]+\.woff2)\)", (katex / "katex.min.css").read_text())
    assert fonts and all((katex / font).exists() for font in fonts)


def test_docstring_math_is_typeset_too(site):
    page = (site / "api" / "designers" / "index.html").read_text()
    display = re.findall(r'<div class="arithmatex">\\\[(.*?)\\\]</div>', page, re.S)
    assert any(r"\text{(LMI1)}" in tex for tex in display)


def test_pages_load_nothing_from_the_network(site):
    remote = re.compile(r'<(?:script|img|iframe)\b[^>]*\bsrc="(?:https?:)?//'
                        r'|<link\b[^>]*\bhref="(?:https?:)?//')
    pages = list(site.rglob("*.html"))
    assert len(pages) > 20
    for page in pages:
        match = remote.search(page.read_text())
        assert match is None, f"{page.relative_to(site)}: {match and match[0]}"
    for sheet in site.joinpath("assets", "katex").glob("*.css"):
        assert not re.search(r"url\((?:https?:)?//|@import", sheet.read_text())


def test_api_cross_references_are_links(site):
    designers = (site / "api" / "designers" / "index.html").read_text()
    rows = designers[designers.index('id="efuzzy.designers.fuzzy_lyapunov.FuzzyLyapunov"'):]
    link = re.compile(r'<a class="autorefs autorefs-internal"[^>]*href="([^"]*)"[^>]*>'
                      r"<code>LMIDesigner</code></a>")
    assert link.search(rows), "the FuzzyLyapunov docstring's :class: reference is not a link"
    architecture = (site / "architecture" / "index.html").read_text()
    assert re.search(r'<a class="autorefs autorefs-internal"[^>]*href="[^"]*api/plants/'
                     r'#efuzzy\.plants\.adapters\.as_plant"', architecture)


def test_docs_speak_of_the_code_not_of_its_history():
    for page in (ROOT / "docs").rglob("*.md"):
        text = page.read_text()
        for pattern in (r"\bissues? [0-9]", r"shared/paper", r"another engineer", r"^Owner:"):
            assert not re.search(pattern, text, re.I | re.M), (page.name, pattern)
