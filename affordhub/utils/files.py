"""Files written all or nothing, and the one policy for an output folder that already exists.

Atomic writes go to a temporary sibling that `os.replace` moves into place, so a reader (or a resumed run)
sees the old file or the new one, never half of one.

The output-folder policy of every command that writes a folder (`convert`, `merge`, `simdata`, `train`,
`eval`, `explore`, `experiment`, `study`, `demo`): a path that is a file, lies under a file or cannot be written is refused,
and so is one that contains, or lies inside, one of the command's inputs (links resolved: `convert SRC SRC/out`
or `merge A A`, whose `--overwrite` would delete the input); a missing or empty folder is used; an existing one
is refused unless `--resume` continues what is in it or `--overwrite` deletes it first, and `--overwrite`
deletes only a folder the command recognises as its own output, and never through a symbolic link.
"""

from __future__ import annotations

import json
import os
import shutil
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any, Literal

from affordhub.errors import AffordhubError


def write_text_atomic(path: str | Path, text: str) -> Path:
    """Write `text` to `path` atomically (creating its folder); returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)
    return path


def write_json_atomic(path: str | Path, data: Any, *, newline: bool = False, **dumps_kwargs: Any) -> Path:
    """Write `json.dumps(data, **dumps_kwargs)` (plus a final newline if asked) to `path` atomically."""
    return write_text_atomic(path, json.dumps(data, **dumps_kwargs) + ("\n" if newline else ""))


def publish_folder(staging: str | Path, final: str | Path) -> Path:
    """Move the complete folder `staging` into place as `final`, replacing an earlier `final`; returns `final`.

    The earlier folder is renamed to `final.old` first and deleted only after the move, so a process killed in
    between leaves `final.old` behind, which `recover_folder(final)` puts back: a reader always finds the old
    folder or the new one, never a mix.
    """
    staging, final = Path(staging), Path(final)
    old = final.with_name(final.name + ".old")
    shutil.rmtree(old, ignore_errors=True)
    if final.exists():
        os.replace(final, old)
    os.replace(staging, final)
    shutil.rmtree(old, ignore_errors=True)
    return final


def recover_folder(final: str | Path) -> bool:
    """Put back the folder a `publish_folder` killed between its two renames left as `final.old`; True if it did."""
    final = Path(final)
    old = final.with_name(final.name + ".old")
    if final.exists() or not old.is_dir():
        return False
    os.replace(old, final)
    return True


def fresh_staging_folder(final: str | Path, suffix: str = ".tmp") -> Path:
    """An empty sibling folder of `final` to build it in (whatever an interrupted run left there is removed)."""
    final = Path(final)
    staging = final.with_name(final.name + suffix)
    shutil.rmtree(staging, ignore_errors=True)
    staging.mkdir(parents=True)
    return staging


def unusable_folder_reason(path: str | Path) -> str | None:
    """Why `path` cannot be used (or created) as an output folder, or None when it can.

    Catches, before anything is written: `path` is an existing file, `path` lies under a file, or the
    folder that would hold it is not writable.
    """
    path = Path(path)
    if path.is_symlink() and not path.exists():
        return f"{path} is a symbolic link to nothing ({os.readlink(path)})"
    if path.exists() and not path.is_dir():
        return f"{path} is a file, not a folder"
    existing = path
    while not existing.exists() and existing != existing.parent:
        existing = existing.parent
    if not existing.is_dir():
        return f"{path} cannot be created: {existing} is a file, not a folder"
    if not os.access(existing, os.W_OK | os.X_OK):
        return f"{path} cannot be written: no write permission on {existing}"
    return None


def overlapping_input(out: str | Path, inputs: Iterable[str | Path]) -> str | None:
    """The first of `inputs` (local paths; others, e.g. Hub ids, are ignored) that is `out`, contains it or
    lies inside it once links are resolved; None when they are apart."""
    final = Path(os.path.realpath(out))
    for given in inputs:
        if not given or not Path(given).exists():
            continue
        source = Path(os.path.realpath(given))
        if final == source or final.is_relative_to(source) or source.is_relative_to(final):
            return str(given)
    return None


def prepare_output_dir(
    out: str | Path,
    *,
    error: type[AffordhubError],
    inputs: Iterable[str | Path] = (),
    resume: bool = False,
    overwrite: bool = False,
    can_resume: bool = True,
    can_overwrite: bool = True,
    occupied: Callable[[Path], bool] | None = None,
    is_ours: Callable[[Path], bool] | None = None,
    what: str = "output",
    delete_on_overwrite: bool = True,
) -> Literal["new", "resume", "overwrite"]:
    """Apply the output-folder policy to `out`; returns what to do: "new", "resume" or "overwrite".

    `inputs`: what the command reads (SRC, datasets, policy folders); `out` may neither be, contain nor lie in
    one. `occupied(out)`: whether `out` holds an earlier output (default: it is a non-empty folder). With
    `overwrite`, a folder that `is_ours` (default: always) is deleted first (unless `delete_on_overwrite` is
    False: the command replaces its files itself); a symbolic link is never deleted through. Raises `error`
    (the command's `AffordhubError`) naming the flag to pass.
    """
    out = Path(out)
    if resume and overwrite:
        raise error("--resume and --overwrite exclude each other")
    problem = unusable_folder_reason(out)
    if problem:
        raise error(problem)
    overlap = overlapping_input(out, inputs)
    if overlap is not None:
        raise error(
            f"{out} and the input {overlap} overlap (one is or contains the other): choose an output folder apart from the inputs"
        )
    is_occupied = occupied(out) if occupied is not None else out.is_dir() and any(out.iterdir())
    if not out.exists() or not is_occupied:
        return "new"
    if overwrite and can_overwrite:
        if is_ours is not None and not is_ours(out):
            raise error(f"{out} is not a {what} folder: refusing to delete it for --overwrite")
        if delete_on_overwrite and out.is_symlink():
            raise error(
                f"{out} is a symbolic link to {os.path.realpath(out)}: --overwrite does not delete through links; "
                "pass the folder itself or remove the link"
            )
        if delete_on_overwrite:
            shutil.rmtree(out)
        return "overwrite"
    if resume and can_resume:
        return "resume"
    flags = [
        flag
        for flag, allowed in (("--resume to continue it", can_resume), ("--overwrite to replace it", can_overwrite))
        if allowed
    ]
    raise error(
        f"{out} already exists: pass {' or '.join(flags)}" if flags else f"{out} already exists: choose another folder"
    )
