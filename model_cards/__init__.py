"""Card templates (Hub YAML header + markdown) for the datasets and policies affordhub writes.

Shipped as package data, so installed copies (not only a source checkout) can render cards.
"""

from importlib.resources import files


def read_template(name: str) -> str:
    """The text of the template `name` (e.g. "dataset_card.md", "policy_card.md")."""
    return files(__name__).joinpath(name).read_text(encoding="utf-8")
