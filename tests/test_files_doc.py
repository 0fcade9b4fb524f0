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


def test_the_schema_defaults_are_the_dataclass_defaults():
    """A key left out of a file means what the dataclass built without it means."""
    import dataclasses

    from trunkbot.behaviors.foods import GraspDistances
    from trunkbot.config import BusConfig, MassConfig, MotionLimits
    from trunkbot.schema import foods, trunk

    pairs = [(BusConfig, trunk.Bus), (MassConfig, trunk.Mass),
             (MotionLimits, trunk.MotionLimitsFile), (GraspDistances, foods.GraspDefaults)]
    for cls, model in pairs:
        for f in dataclasses.fields(cls):
            assert model.model_fields[f.name].default == f.default, (cls.__name__, f.name)
