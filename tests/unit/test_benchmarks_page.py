"""BENCHMARKS.md is a results page: the block `maglev bench` writes between its markers, the
method and what bounds each figure, within 200 lines; the dated investigations live in
docs/investigations/, and no source cites a chapter of them as one of BENCHMARKS.md."""

import pathlib
import re

ROOT = pathlib.Path(__file__).resolve().parents[2]
PAGE = ROOT / "BENCHMARKS.md"
# `BENCHMARKS.md, "Some chapter"`, `BENCHMARKS.md, History`, `BENCHMARKS.md records ("Some chapter")`
CHAPTER = re.compile(r"BENCHMARKS\.md(?:,\s*|[ \t]+\(|[ \t]+[a-z]+[ \t]+\()"
                     r"(\"[^\"]{1,80}\"|“[^”]{1,80}”|[A-Z][a-z]+\b)")


def chapters_cited(text: str):
    return [m.group(1) for m in CHAPTER.finditer(text)]


def test_the_page_is_a_results_page_of_at_most_200_lines_with_the_generated_block():
    text = PAGE.read_text()
    lines = text.splitlines()
    assert len(lines) <= 200, len(lines)
    begin = [i for i, line in enumerate(lines) if line.startswith("<!-- bench:begin")]
    end = [i for i, line in enumerate(lines) if line.startswith("<!-- bench:end")]
    assert len(begin) == len(end) == 1 and begin[0] < end[0]
    headings = [line for line in lines if line.startswith("## ")]
    assert {"## Method", "## Figures", "## What bounds each figure"} <= set(headings), headings
    assert "docs/investigations/" in text


def test_no_source_cites_a_chapter_of_the_page():
    found = []
    for folder in ("src", "benchmarks", "tests"):
        for path in (ROOT / folder).rglob("*"):
            if (path.suffix in (".py", ".xml", ".yaml", ".md") and path.is_file()
                    and path != pathlib.Path(__file__).resolve()):
                for chapter in chapters_cited(path.read_text()):
                    found.append(f"{path.relative_to(ROOT)}: BENCHMARKS.md {chapter}")
    assert not found, "\n".join(found)


def test_the_check_finds_a_cited_chapter():
    """The check can fail: the citation forms the sources used before the move."""
    page = "BENCHMARKS" + ".md"
    assert chapters_cited(f'the chain ({page}, "Why the loop was late")') == [
        '"Why the loop was late"']
    assert chapters_cited(f"at once ({page}, History);") == ["History"]
    assert chapters_cited(f"written by `maglev bench` into {page}.") == []
    assert chapters_cited(f"every node; {page}); a sample") == []
    assert chapters_cited(f'investigation that\n{page} records ("Why the loop was late").') == [
        '"Why the loop was late"']
    assert chapters_cited(f'numerics ({page}, "Why\nthe loop was late")') == [
        '"Why\nthe loop was late"']
    assert chapters_cited(f'return cwd / "{page}"\n    x = "y"') == []
