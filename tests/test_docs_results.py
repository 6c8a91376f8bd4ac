"""docs/results reproduces through the public interface, and every relative link of the docs resolves.

Nothing here runs the result scripts: each folder under docs/results has a README.md and a run.sh, every run.sh
invokes only `affordhub`, `python -m affordhub`, `make`, the benchmark scripts or standard shell tools, and any
Python file there compiles, is lint-clean under ruff and uses no private name of the package.
"""

from __future__ import annotations

import ast
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "docs" / "results"
IMAGES = ROOT / "docs" / "images"

SHELL_BUILTINS = ("set", "export", "cd", "echo", "printf", "test", "[", "[[", "true", "false", "wait", "exit", "read")
SHELL_UTILITIES = ("mkdir", "cat", "tee", "cp", "mv", "ls", "head", "tail", "grep", "sed", "awk", "sort", "uniq", "wc")
MORE_UTILITIES = ("tr", "cut", "seq", "basename", "dirname", "date", "sleep", "touch", "env", "nproc")
SHELL_TOOLS = frozenset(SHELL_BUILTINS + SHELL_UTILITIES + MORE_UTILITIES)
SHELL_KEYWORDS = frozenset(["time", "if", "then", "else", "elif", "fi", "do", "done", "while", "until", "!", "{", "}"])
SKIPPED_SEGMENTS = frozenset({"for", "case", "esac"})
SEPARATORS = frozenset({";", "&&", "||", "|", "&", "(", ")", ";;"})
ASSIGNMENT = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*=")
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")


def private_names(source: str) -> list[str]:
    """Private names a script uses: `from affordhub... import _x`, `import affordhub._x`, or any `obj._x`."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.ImportFrom) and (node.module or "").split(".")[0] == "affordhub":
            parts = node.module.split(".")
            found += [f"{node.module}" for part in parts if part.startswith("_") and not part.startswith("__")]
            found += [f"{node.module}.{a.name}" for a in node.names if a.name.startswith("_")]
        elif isinstance(node, ast.Import):
            for alias in node.names:
                parts = alias.name.split(".")
                if parts[0] == "affordhub" and any(p.startswith("_") and not p.startswith("__") for p in parts):
                    found.append(alias.name)
        elif isinstance(node, ast.Attribute) and node.attr.startswith("_") and not node.attr.startswith("__"):
            found.append(f".{node.attr}")
    return found


def shell_commands(script: str) -> list[list[str]]:
    """The simple commands of a shell script, each as its words (comments, assignments and keywords dropped)."""
    commands = []
    for line in script.replace("\\\n", " ").splitlines():
        lexer = shlex.shlex(line, posix=True, punctuation_chars=True)
        lexer.whitespace_split = True
        segment: list[str] = []
        for token in [*lexer, ";"]:
            if token not in SEPARATORS:
                segment.append(token)
                continue
            while segment and (segment[0] in SHELL_KEYWORDS or ASSIGNMENT.match(segment[0])):
                segment.pop(0)
            if segment and segment[0] not in SKIPPED_SEGMENTS:
                commands.append(segment)
            segment = []
    return commands


def disallowed_command(words: list[str]) -> str | None:
    """None when `words` runs affordhub, make, a benchmark script or a standard shell tool; else the command."""
    program = words[0]
    if program in SHELL_TOOLS or program in ("affordhub", "make"):
        return None
    if program in ("python", "python3") and len(words) > 1:
        if words[1:3] == ["-m", "affordhub"] or words[1:3] == ["-m", "affordhub.cli"]:
            return None
        script = words[1]
        if script.startswith("benchmarks/") and script.endswith(".py") and (ROOT / script).is_file():
            return None
    return " ".join(words)


def result_folders() -> list[Path]:
    return sorted(p for p in RESULTS.iterdir() if p.is_dir())


def doc_files() -> list[Path]:
    return [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md")), *sorted(RESULTS.glob("*/README.md"))]


def test_checkers_catch_what_they_look_for():
    assert private_names("from affordhub.policies.affordance import _to_model_input\n") == [
        "affordhub.policies.affordance._to_model_input"
    ]
    assert private_names("import affordhub._internal\n") == ["affordhub._internal"]
    assert private_names("policy._action_chunk(x)\n") == ["._action_chunk"]
    assert private_names("from affordhub.metrics import run_metrics\nprint(run_metrics.__doc__)\n") == []
    script = (
        'set -e\nOUT=${1:-x}\nfor s in 1 2; do\n  affordhub eval --out "$OUT/$s"  # comment\ndone\n'
        "if [ -d x ]; then n=2; fi\ntime make demo && python -m affordhub metrics --help | tee log\n"
        "/usr/bin/python3 -c 'import os'\n"
    )
    commands = shell_commands(script)
    assert [c[0] for c in commands] == ["set", "affordhub", "[", "make", "python", "tee", "/usr/bin/python3"]
    assert [disallowed_command(c) for c in commands if disallowed_command(c)] == ["/usr/bin/python3 -c import os"]
    assert disallowed_command(["python", "benchmarks/no_such_benchmark.py"]) is not None


def test_every_result_folder_has_readme_and_run_script():
    folders = result_folders()
    assert folders, "docs/results has no result folder"
    for folder in folders:
        missing = [name for name in ("README.md", "run.sh") if not (folder / name).is_file()]
        assert not missing, f"{folder.relative_to(ROOT)} lacks {', '.join(missing)}"


@pytest.mark.parametrize("script", sorted(RESULTS.rglob("*.sh")), ids=lambda p: str(p.relative_to(RESULTS)))
def test_run_scripts_use_only_the_public_interface(script: Path):
    text = script.read_text()
    assert shell_commands(text), f"{script} runs nothing"
    functions = set(re.findall(r"^\s*([A-Za-z_]\w*)\s*\(\)\s*\{", text, re.MULTILINE))  # their bodies are checked
    bad = [cmd for words in shell_commands(text) if words[0] not in functions and (cmd := disallowed_command(words))]
    assert not bad, f"{script.relative_to(ROOT)} runs more than affordhub, make or shell tools: {bad}"


def test_result_python_compiles_uses_no_private_name_and_is_lint_clean():
    scripts = sorted(RESULTS.rglob("*.py"))
    for script in scripts:
        source = script.read_text()
        compile(source, str(script), "exec")
        assert not private_names(source), f"{script.relative_to(ROOT)} uses private names {private_names(source)}"
    if not scripts:
        return
    ruff = shutil.which("ruff", path=str(Path(sys.executable).parent)) or shutil.which("ruff")
    assert ruff, "ruff is not installed (pip install -e '.[test]')"
    paths = [str(p) for p in scripts]
    for args in (["check", "--no-cache", *paths], ["format", "--check", "--no-cache", *paths]):
        result = subprocess.run([ruff, *args], cwd=ROOT, capture_output=True, text=True)
        assert result.returncode == 0, result.stdout + result.stderr


def test_relative_links_resolve():
    broken = []
    for doc in doc_files():
        for target in LINK.findall(doc.read_text()):
            if re.match(r"^[a-z][a-z0-9+.-]*:", target) or target.startswith("#"):
                continue
            path = target.split("#", 1)[0]
            if not (doc.parent / path).exists():
                broken.append(f"{doc.relative_to(ROOT)}: {target}")
    assert not broken, "broken links: " + "; ".join(broken)


def test_every_image_in_docs_images_is_referenced():
    text = "\n".join(doc.read_text() for doc in doc_files())
    unreferenced = [p.name for p in sorted(IMAGES.iterdir()) if f"images/{p.name}" not in text]
    assert not unreferenced, f"docs/images holds images no doc shows: {unreferenced}"
