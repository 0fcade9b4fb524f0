"""Servo body dimensions, W x H x D in mm, from each model's e-manual page ("Dimensions (W x H x
D)", the page in `trunkbot.hardware.control_table.ModelSpec.emanual`). W is the thinnest side on
every X-series model; a dual-axis 2XL430/2XC430 body is one block for both axes."""

from __future__ import annotations

DIMENSIONS_MM: dict[str, tuple[float, float, float]] = {
    "XM540-W270": (33.5, 58.5, 44.0),
    "XM540-W150": (33.5, 58.5, 44.0),
    "XM430-W350": (28.5, 46.5, 34.0),
    "XM430-W210": (28.5, 46.5, 34.0),
    "XL430-W250": (28.5, 46.5, 34.0),
    "2XL430-W250": (36.0, 46.5, 36.0),
    "2XC430-W250": (36.0, 46.5, 36.0),
    "XC330-M288": (20.0, 34.0, 26.0),
    "XL330-M288": (20.0, 34.0, 26.0),
}


def dimensions_mm(model: str) -> tuple[float, float, float]:
    """(W, H, D) mm of ``model``; KeyError names a model without data."""
    try:
        return DIMENSIONS_MM[model]
    except KeyError:
        raise KeyError(f"no body dimensions for {model} in trunkbot.hardware.dimensions") \
            from None
