"""The repository stands alone: every Markdown document that one of its files cites (by a name
ending in ``.md``) is in the repository: at that path from the root, from the citing file's
folder, or in ``docs/``. A citation of a document kept elsewhere (the design notes the project
started from) fails here."""

import pathlib
import re

ROOT = pathlib.Path(__file__).resolve().parents[2]
SKIP = {".venv", ".git", "build", "install", "log", "__pycache__", ".pytest_cache"}
SUFFIXES = {".py", ".md", ".yaml", ".yml", ".toml", ".txt", ".cfg", ".xml", ".sh", ""}
CITED = re.compile(r"[A-Za-z0-9_./-]*[A-Za-z0-9_-]+\.md\b")
URL = re.compile(r"[A-Za-z][A-Za-z0-9+.-]*://\S+")  # a web address names no file here


def repository_files():
    for path in ROOT.rglob("*"):
        rel = path.relative_to(ROOT)
        if (path.is_file() and not SKIP.intersection(rel.parts)
                and not rel.parts[0].startswith("bags_")
                and (path.suffix in SUFFIXES or path.name == "Makefile")
                and path.stat().st_size < 2_000_000):
            yield path


def resolves(name: str, citing: pathlib.Path) -> bool:
    """Whether ``name`` is a file of the repository (a path that leaves it does not count)."""
    for p in (ROOT / name, citing.parent / name, ROOT / "docs" / name):
        p = p.resolve()
        if p.is_file() and p.is_relative_to(ROOT):
            return True
    return False


def test_every_cited_markdown_document_is_in_the_repository():
    missing = []
    for path in repository_files():
        try:
            text = path.read_text()
        except UnicodeDecodeError:
            continue
        for name in set(CITED.findall(URL.sub(" ", text))):
            if not resolves(name, path):
                missing.append(f"{path.relative_to(ROOT)} cites {name}")
    assert not missing, "\n".join(sorted(missing))


def test_the_check_finds_a_document_that_is_not_here():
    """The check can fail: a citation of a design note kept outside the repository (the name
    is put together here, so that this file cites nothing itself)."""
    citing = ROOT / "docs" / "README.md"
    absent = "DESIGN" + ".md"
    assert resolves("physics.md", citing)
    assert not resolves(absent, citing)
    assert not resolves("../shared/" + absent, citing)  # beside the repository, not in it
    assert CITED.findall(f"see ../shared/{absent}, section 3") == ["../shared/" + absent]
    assert not resolves("/work/shared/" + absent, citing)  # an absolute path counts too
    text = f"https://example.org/{absent} and /work/shared/{absent}"
    assert CITED.findall(URL.sub(" ", text)) == ["/work/shared/" + absent]
