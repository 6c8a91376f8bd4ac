"""Publish a converted dataset on the Hugging Face Hub with huggingface-hub."""

from __future__ import annotations

from pathlib import Path

from affordhub.errors import AffordhubError


class HubPushError(AffordhubError):
    """The upload failed (offline, not logged in, no rights); the local dataset is untouched."""

    exit_code = 1  # the conversion itself succeeded


def push_dataset(root: Path, repo_id: str, *, private: bool = False) -> str:
    """Upload the dataset folder (card included) to the dataset repo `repo_id` and tag it with the
    LeRobot codebase version, as `LeRobotDataset.push_to_hub` does; returns the repo URL.
    """
    from huggingface_hub import HfApi
    from huggingface_hub.errors import HfHubHTTPError, OfflineModeIsEnabled
    from lerobot.datasets.dataset_metadata import CODEBASE_VERSION

    if "/" not in repo_id or repo_id.startswith("local/"):
        raise HubPushError(f"--push-to-hub needs --repo-id <user or org>/<name>, got {repo_id!r}")
    api = HfApi()
    try:
        url = api.create_repo(repo_id=repo_id, repo_type="dataset", private=private, exist_ok=True)
        api.upload_folder(
            repo_id=repo_id, repo_type="dataset", folder_path=str(root), ignore_patterns=["images/", ".affordhub_work/"]
        )
        api.create_tag(repo_id, tag=CODEBASE_VERSION, repo_type="dataset", exist_ok=True)
    except OfflineModeIsEnabled as error:
        raise HubPushError(
            f"cannot push {repo_id}: the Hugging Face Hub is unreachable in offline mode (HF_HUB_OFFLINE=1)"
        ) from error
    except (HfHubHTTPError, OSError, ValueError) as error:
        raise HubPushError(f"cannot push {repo_id}: {type(error).__name__}: {error}") from error
    return str(url)
