"""VQ-VAE shapes, EMA codebook behaviour (data init, dead-code restart) and that it learns."""

import torch

from affordhub.policies.affordance.configuration_affordance import AffordanceConfig
from affordhub.policies.affordance.vqvae import VQVAE, EMAQuantizer, codebook_stats


def tiny_config(**kw):
    return AffordanceConfig(
        device="cpu",
        image_size=16,
        vq_num_downsamples=2,
        vq_hidden_channels=16,
        vq_res_channels=8,
        codebook_size=32,
        codebook_dim=8,
        **kw,
    )


def test_shapes_for_presets_and_128px():
    for config, latent in [
        (AffordanceConfig.from_preset("small", device="cpu"), 8),
        (AffordanceConfig.from_preset("paper", device="cpu"), 32),
        (AffordanceConfig.from_preset("small", device="cpu", image_size=128, vq_num_downsamples=3), 16),
    ]:
        model = VQVAE(config).eval()
        images = torch.rand(2, 3, config.image_size, config.image_size)
        codes = model.encode(images)
        assert codes.shape == (2, latent, latent) and config.latent_size == latent
        decoded = model.decode(codes)
        assert decoded.shape == images.shape and decoded.min() >= 0 and decoded.max() <= 1


def test_codebook_initialised_from_data_and_dead_codes_restarted():
    torch.manual_seed(0)
    quantizer = EMAQuantizer(codebook_size=16, dim=4, dead_code_threshold=1.0).train()
    latents = torch.randn(8, 4, 4, 4) + 10.0  # far away from the random initial codebook
    quantizer(latents)
    flat = latents.permute(0, 2, 3, 1).reshape(-1, 4)
    # every code is now (close to) an encoder output, not the N(0, 1/D) init
    assert (quantizer.codebook.norm(dim=1) > 15).all()
    # a code nobody uses decays below the threshold and is restarted at an encoder output
    quantizer.codebook[3] = -100.0
    quantizer.ema_count[3] = 0.5
    quantizer(latents)
    assert torch.cdist(quantizer.codebook[3:4], flat).min() < 1e-4


def test_stats_perplexity_and_usage():
    stats = codebook_stats(torch.arange(8).repeat(4), 16)
    assert abs(stats["perplexity"] - 8.0) < 1e-4 and stats["usage"] == 0.5


def test_reconstruction_improves_and_codebook_stays_used():
    torch.manual_seed(0)
    config = tiny_config()
    model = VQVAE(config).train()
    images = torch.zeros(16, 3, 16, 16)
    for i in range(16):  # one coloured square per image
        y, x = divmod(i, 4)
        images[i, i % 3, 4 * y : 4 * y + 4, 4 * x : 4 * x + 4] = 1.0
    optimizer = torch.optim.Adam(model.parameters(), lr=3e-3)
    first = None
    for _ in range(40):
        out = model(images)
        optimizer.zero_grad()
        out.loss.backward()
        optimizer.step()
        first = first if first is not None else out.reconstruction_loss.item()
    assert out.reconstruction_loss.item() < 0.5 * first
    assert out.stats["usage"] * config.codebook_size >= 2  # more than one code in use (no collapse)


def test_code_flicker_counts_code_changes_only_where_the_pixels_stayed():
    from affordhub.training.metrics import code_flicker

    current = torch.zeros(1, 3, 8, 8)
    goal = current.clone()
    goal[0, :, 0:4, 0:4] = 1.0  # the top-left cell of a 2x2 grid changes
    codes = torch.tensor([[[1, 2], [3, 4]]])
    assert code_flicker(current, goal, codes, codes) == (0, 3)
    moved_code = torch.tensor([[[9, 2], [3, 4]]])  # only the changed cell's code differs: no flicker
    assert code_flicker(current, goal, codes, moved_code) == (0, 3)
    flickering = torch.tensor([[[9, 2], [3, 7]]])  # and an unchanged cell's code too
    assert code_flicker(current, goal, codes, flickering) == (1, 3)
    rounding = current + 2 / 255  # within the tolerance: still unchanged
    assert code_flicker(current, rounding, codes, flickering) == (2, 4)


def test_local_codes_depend_on_their_own_cell_only():
    torch.manual_seed(0)
    config = AffordanceConfig.from_preset("small", vq_local_codes=True)
    model = VQVAE(config).eval()
    images = torch.rand(2, 3, 64, 64)
    changed = images.clone()
    changed[:, :, 8:16, 24:32] = torch.rand(2, 3, 8, 8)  # one 8x8 cell: code cell (1, 3)
    latents, latents_changed = model.encoder(images * 2 - 1), model.encoder(changed * 2 - 1)
    moved = (latents - latents_changed).abs().amax(1) > 0
    assert moved[:, 1, 3].all() and moved.sum() == 2
    overlapping = VQVAE(AffordanceConfig.from_preset("small")).eval()  # the default encoder mixes neighbours in
    assert ((overlapping.encoder(images * 2 - 1) - overlapping.encoder(changed * 2 - 1)).abs().amax(1) > 0).sum() > 2
