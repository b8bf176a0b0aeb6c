"""``docs/defaults.md`` and ``docs/body_models.md``: the two studies' pages, from their
results documents (``validation/output/{defaults,body_models}.json``; a ``--quick`` run's
``*_quick.json``). The pages' text is the studies' own (``docs_page``)."""

from __future__ import annotations

from pathlib import Path

from validation import body_models, defaults

from .common import DOCS, load, rel

OUT = Path(__file__).resolve().parent.parent / "validation" / "output"


def _page(out: Path, docs: Path, stem: str, figure: str, title: str, module) -> str:
    """A study's page from its results document in ``out`` (the full one, else the quick
    one; ``figure``: the figure's file name after the stem), or how to make them."""
    for s in (stem, f"{stem}_quick"):
        if (out / f"{s}.json").exists():
            return module.docs_page(load(out / f"{s}.json"), rel(out / f"{s}{figure}", docs))
    return (f"# {title}\n\nNo results yet: run `python -m {module.__name__}`, then "
            "`python -m report docs`.\n")


def defaults_page(out: Path = OUT, docs: Path = DOCS) -> str:
    """docs/defaults.md from ``out``'s defaults results."""
    return _page(out, docs, "defaults", "_front.png", "The defaults and the paper profile",
                 defaults)


def body_models_page(out: Path = OUT, docs: Path = DOCS) -> str:
    """docs/body_models.md from ``out``'s body-model results."""
    return _page(out, docs, "body_models", ".png", "The body models", body_models)
