"""Where a LeRobot dataset lives: a local folder, or a Hub repo id (e.g. an Open-X port under `lerobot/`).

`resolve_dataset_root("lerobot/berkeley_autolab_ur5")` finds the dataset on disk the way lerobot does, without
asking the Hub when a complete copy is at hand:
1. a folder path that exists is used as it is;
2. `$HF_LEROBOT_HOME/<repo_id>` (lerobot's own copy of a dataset, e.g. one recorded or converted there);
3. the Hugging Face cache under `$HF_LEROBOT_HOME/hub` (`datasets--<org>--<name>/snapshots/...`), through
   `huggingface_hub.snapshot_download`: with `HF_HUB_OFFLINE=1` only the cached snapshot of the revision is used,
   online the missing files are downloaded first.
"""

from __future__ import annotations

import re
from pathlib import Path

HUB_REPO_ID = re.compile(r"^[\w.-]+/[\w.-]+$")
# The dataset format revision lerobot 0.6.1 reads; LeRobot datasets on the Hub are tagged with it.
DEFAULT_REVISION = "v3.0"


def is_hub_repo_id(source: str | Path) -> bool:
    """True for "org/name" strings that are not an existing path (and do not look like one)."""
    text = str(source)
    return bool(HUB_REPO_ID.match(text)) and not text.startswith((".", "~")) and not Path(text).exists()


def resolve_dataset_root(source: str | Path, revision: str | None = None) -> Path:
    """The local folder of a LeRobot dataset given as a folder or a Hub repo id (see the module docstring).

    Raises FileNotFoundError (naming the source and where it was looked for) when neither a folder nor a cached
    or downloadable Hub dataset is found.
    """
    if not is_hub_repo_id(source):
        root = Path(source)
        if not (root / "meta" / "info.json").is_file():
            raise FileNotFoundError(f"{root} is not a LeRobot dataset (no meta/info.json)")
        return root
    from huggingface_hub import constants as hub_constants
    from huggingface_hub import snapshot_download
    from huggingface_hub.errors import HfHubHTTPError, LocalEntryNotFoundError, RepositoryNotFoundError
    from lerobot.utils import constants

    repo_id = str(source)
    local = constants.HF_LEROBOT_HOME / repo_id
    if (local / "meta" / "info.json").is_file():
        return local
    cache = constants.HF_LEROBOT_HOME / "hub"
    revision = revision or DEFAULT_REVISION
    try:
        root = Path(snapshot_download(repo_id, repo_type="dataset", revision=revision, cache_dir=cache))
    except LocalEntryNotFoundError as e:
        where = "the Hub is offline (HF_HUB_OFFLINE=1)" if hub_constants.HF_HUB_OFFLINE else "the Hub cannot be reached"
        raise FileNotFoundError(
            f"{repo_id}: not a folder, not in {local}, not in the Hugging Face cache {cache} (revision {revision}), "
            f"and {where}"
        ) from e
    except (RepositoryNotFoundError, HfHubHTTPError) as e:
        raise FileNotFoundError(f"{repo_id}: no such dataset (revision {revision}) on the Hub ({e})") from e
    if not (root / "meta" / "info.json").is_file():
        raise FileNotFoundError(f"{repo_id}: the Hub repository (revision {revision}) is not a LeRobot dataset")
    return root
