"""docs/files.md and docs/schema/*.json say what the schema checks: regenerating them from the
models changes nothing, and every key of every file model is in the doc."""

from __future__ import annotations

from trunkbot.schema import docs


def test_the_key_tables_are_what_the_models_generate():
    text = docs.DOC.read_text()
    assert docs.render(text) == text, "run: python -m trunkbot.schema.docs"


def test_every_key_is_documented():
    text = docs.DOC.read_text()
    for name, model in docs.MODELS.items():
        for path, *_ in docs.rows(model):
            assert f"| `{path}` |" in text, f"{name}: {path}"


def test_the_json_schemas_are_current():
    for name, text in docs.json_schemas().items():
        assert (docs.SCHEMA_DIR / name).read_text() == text, "run: python -m trunkbot.schema.docs"
