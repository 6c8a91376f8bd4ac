"""What the CVAE and Pix2Pix goal models share: Hub packaging (safetensors + config only) and seeded sampling."""

from __future__ import annotations

import os
from contextlib import contextmanager

import torch
from huggingface_hub import PyTorchModelHubMixin, constants, hf_hub_download

from affordhub.utils.weights import load_weights


class GoalModelHubMixin(PyTorchModelHubMixin):
    """`PyTorchModelHubMixin` that loads `model.safetensors` only (never a pickle) and checks every tensor.

    `save_pretrained(dir)` writes `config.json` (the config dataclass, with its `type`) and `model.safetensors`;
    `from_pretrained(folder | repo_id)` reads them from a folder, the HF cache (HF_HUB_OFFLINE=1) or the Hub.
    """

    @classmethod
    def _from_pretrained(
        cls,
        *,
        model_id: str,
        revision,
        cache_dir,
        force_download,
        local_files_only,
        token,
        map_location: str = "cpu",
        strict: bool = True,
        **model_kwargs,
    ):
        model = cls(**model_kwargs)
        if os.path.isdir(model_id):
            model_file = os.path.join(model_id, constants.SAFETENSORS_SINGLE_FILE)
            if not os.path.isfile(model_file):
                raise FileNotFoundError(f"{model_file}: file not found")
        else:
            model_file = hf_hub_download(
                repo_id=model_id,
                filename=constants.SAFETENSORS_SINGLE_FILE,
                revision=revision,
                cache_dir=cache_dir,
                force_download=force_download,
                token=token,
                local_files_only=local_files_only,
            )
        load_weights(model, model_file)
        return model.to(map_location)


@contextmanager
def seeded_global_rng(generator: torch.Generator | None):
    """Run a block whose randomness (e.g. dropout) comes from torch's global RNG, seeded from `generator`."""
    if generator is None:
        yield
        return
    seed = int(torch.randint(2**62, (), generator=generator, device=generator.device))
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        yield


def check_images(images: torch.Tensor, image_size: int) -> torch.Tensor:
    """Validate (B, 3, S, S) float images in [0, 1] for a model of `image_size`."""
    if not torch.is_tensor(images) or images.ndim != 4 or images.shape[1] != 3 or not images.is_floating_point():
        raise ValueError(
            f"images must be a float tensor (B, 3, H, W) in [0, 1], got {getattr(images, 'shape', type(images))}"
        )
    if tuple(images.shape[-2:]) != (image_size, image_size):
        raise ValueError(
            f"images are {images.shape[-2]}x{images.shape[-1]}, this model takes {image_size}x{image_size}"
        )
    return images.float()


def num_halvings(image_size: int, down_to: int) -> int:
    """How many stride-2 steps take `image_size` to `down_to` (ValueError unless a power-of-two ratio)."""
    count, size = 0, image_size
    while size > down_to:
        if size % 2:
            raise ValueError(f"image_size {image_size} must be {down_to} times a power of two")
        size //= 2
        count += 1
    if size != down_to:
        raise ValueError(f"image_size {image_size} must be {down_to} times a power of two")
    return count
