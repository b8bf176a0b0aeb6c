"""``docs/defaults.md`` and ``docs/body_models.md``: the two studies' pages, from their
results documents (``validation/output/{defaults,body_models}.json``; a ``--quick`` run's
``*_quick.json``). The pages' text is the studies' own (``docs_page``)."""

from __future__ import annotations

from pathlib import Path

from validation import body_models, defaults

from .common import DOCS, load, rel

OUT = Path(__file__).resolve().parent.parent / "validation" / "output"


def _document(out: Path, stem: str) -> tuple[dict, str] | None:
    """The results document of a study in ``out`` (the full one, else the quick one) and
    its file stem; None when neither is there."""
    for s in (stem, f"{stem}_quick"):
        if (out / f"{s}.json").exists():
            return load(out / f"{s}.json"), s
    return None


def _missing(title: str, command: str) -> str:
    return f"# {title}\n\nNo results yet: run `{command}`, then `python -m report docs`.\n"


def defaults_page(out: Path = OUT, docs: Path = DOCS) -> str:
    """docs/defaults.md from ``out``'s defaults results."""
    found = _document(out, "defaults")
    if found is None:
        return _missing("The defaults and the paper profile", "python -m validation.defaults")
    doc, stem = found
    return defaults.docs_page(doc, rel(out / f"{stem}_front.png", docs))


def body_models_page(out: Path = OUT, docs: Path = DOCS) -> str:
    """docs/body_models.md from ``out``'s body-model results."""
    found = _document(out, "body_models")
    if found is None:
        return _missing("The body models", "python -m validation.body_models")
    doc, stem = found
    return body_models.docs_page(doc, rel(out / f"{stem}.png", docs))
