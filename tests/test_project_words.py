"""The project speaks only of itself: no tracked file's name or text labels the stretch of work that made it.

How the project was built lives in the git history, not in its files. Library identifiers that contain such a
word are not matched: `start_new_session` (a `subprocess` option) has no word boundary before it.
"""

import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PROCESS_WORDS = re.compile(r"\bsession[-_ ]?\d+|\bsessions?\b|\bwork[- ]periods?\b", re.IGNORECASE)


def tracked_files() -> list[str]:
    """The paths git tracks in this checkout (relative to its root)."""
    try:
        listed = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True)
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout: no tracked files to read")
    return [path for path in listed.stdout.decode().split("\0") if path]


def process_words(text: str) -> list[str]:
    """The process words in `text`, as they are written."""
    return [match.group(0) for match in PROCESS_WORDS.finditer(text)]


def test_the_pattern_finds_process_words_and_leaves_library_names():
    # The examples are assembled so that this file's own text holds none of the words it looks for.
    word, period = "sess" + "ion", "work" + " period"
    assert process_words(f"Measured in {word.title()} 9, see {word}24/ and the {word}s after it") == [
        f"{word.title()} 9",
        f"{word}24",
        f"{word}s",
    ]
    assert process_words(f"a {period}; Popen(command, start_new_{word}=True)") == [period]


def test_no_tracked_file_names_or_mentions_how_the_project_was_built():
    found = []
    for path in tracked_files():
        if words := process_words(path):
            found.append(f"{path}: its name ({', '.join(words)})")
        file = ROOT / path
        if not file.is_file():  # deleted in the work tree, or a submodule
            continue
        data = file.read_bytes()
        if b"\0" in data[:8192]:  # binary: images, videos, weights
            continue
        text = data.decode("utf-8", errors="replace")
        if not PROCESS_WORDS.search(text):
            continue
        for number, line in enumerate(text.splitlines(), 1):
            if words := process_words(line):
                found.append(f"{path}:{number}: {', '.join(words)}")
    assert not found, f"{len(found)} process words in tracked files:\n" + "\n".join(found[:50])
