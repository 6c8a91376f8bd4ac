"""Small utilities shared by every layer above (the lowest layer: nothing here imports another affordhub package).

- `affordhub.utils.options`: dataclass options <-> argparse arguments (the CLI of a typed options class);
- `affordhub.utils.files`: atomic file writes and the refuse / `--resume` / `--overwrite` output-folder policy;
- `affordhub.utils.pool`: the `spawn` process pool every parallel stage uses (and starting all its workers at once);
- `affordhub.utils.images`: uint8 channels-last <-> float channels-first images, centre-crop resizing, grids;
- `affordhub.utils.generators`: one random generator per image of a batched sampling call;
- `affordhub.utils.weights`: safetensors weights checked (names, shapes, dtype kinds, finite values) before use;
- `affordhub.utils.bounds`: the checked ranges of config fields and sampling arguments that size memory or work.
"""
