"""The layout of the repository: small modules, no private names across modules, nothing that
points outside the repository, a README module map that matches the tree."""

from __future__ import annotations

import ast
import pathlib
import re
import subprocess

REPO = pathlib.Path(__file__).resolve().parents[1]
PACKAGE = REPO / "needleplan"
MAX_LINES = 600


def _modules() -> list[pathlib.Path]:
    return sorted(PACKAGE.rglob("*.py"))


def test_no_module_is_over_600_lines() -> None:
    long = {str(p.relative_to(REPO)): n for p in _modules() if (n := len(p.read_text().splitlines())) > MAX_LINES}
    assert not long, long


def test_no_private_name_is_imported_across_modules() -> None:
    found = []
    for p in _modules():
        for node in ast.walk(ast.parse(p.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module != "__future__" and (node.level > 0 or (
                    node.module or "").startswith("needleplan")):
                found += [f"{p.relative_to(REPO)}: {a.name}" for a in node.names
                          if a.name.startswith("_") and not a.name.startswith("__")]
                if node.module and any(part.startswith("_") and not part.startswith("__")
                                       for part in node.module.split(".")):
                    found.append(f"{p.relative_to(REPO)}: module {node.module}")
    assert not found, found


def _tracked_text_files() -> list[pathlib.Path]:
    """The repository's text files (git's list when this is a checkout)."""
    try:
        names = subprocess.run(["git", "-C", str(REPO), "ls-files"], capture_output=True, text=True,
                               check=True).stdout.split()
        files = [REPO / n for n in names]
    except (OSError, subprocess.CalledProcessError):
        files = [p for p in REPO.rglob("*") if not ({".git", "__pycache__", ".hypothesis"} & set(p.parts))]
    return [p for p in files if p.is_file() and p.suffix in {".py", ".md", ".toml", ".txt", ""}]


def test_nothing_refers_to_a_path_outside_the_repository() -> None:
    # the conventions and the coursework report lived beside the repository, where no user
    # finds them; docs/conventions.md is the project's own
    pattern = re.compile(r"\.\./shared|(?<!docs/)\bCONVENTIONS\.md|shared/seed|\b[Tt]he seed\b|\bseed's\b|"
                         r"\bseed move\b")
    hits = [f"{p.relative_to(REPO)}:{i + 1}" for p in _tracked_text_files() if p.name != "test_layout.py"
            for i, line in enumerate(p.read_text(errors="replace").splitlines()) if pattern.search(line)]
    assert not hits, hits


def test_the_readme_module_map_matches_the_tree() -> None:
    text = (REPO / "README.md").read_text()
    block = re.search(r"```\nneedleplan/\n(.*?)```", text, re.S)
    assert block, "the README has a module map: a code block that starts with needleplan/"
    listed = set()
    folder = ""
    for line in block.group(1).splitlines():
        name = line.strip().split()[0] if line.strip() else ""
        if not name:
            continue
        if line.startswith("    ") and folder:
            listed.add(folder + name)
        elif name.endswith("/"):
            folder = name
            listed.add(name)
        else:
            folder = ""
            listed.add(name)
    actual = {str(p.relative_to(PACKAGE)) for p in _modules() if p.name != "__init__.py"}
    actual |= {str(p.relative_to(PACKAGE)) + "/" for p in PACKAGE.iterdir() if p.is_dir() and p.name != "__pycache__"}
    files = {x for x in listed if not x.endswith("/")}
    assert files <= actual, sorted(files - actual)
    assert actual - {a for a in actual if a.endswith("/")} <= files, sorted(actual - files - {a for a in actual if
                                                                                              a.endswith("/")})
