"""Checks of a written figure (console/plotting.py): a valid PNG and an SVG that parses as XML and
carries the expected texts (axis labels, titles). Not pixels: the style may change, the content
may not."""

from __future__ import annotations

import struct
import xml.etree.ElementTree as ET
from pathlib import Path

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def svg_texts(svg: Path) -> str:
    """Every text of an SVG, joined by newlines."""
    root = ET.parse(svg).getroot()
    assert root.tag == "{http://www.w3.org/2000/svg}svg", root.tag
    return "\n".join("".join(el.itertext()) for el in root.iter("{http://www.w3.org/2000/svg}text"))


def check_figure(base: Path, *texts: str) -> str:
    """`base`.png is a PNG of a plausible size and `base`.svg an SVG holding each of `texts`.
    Returns the SVG's texts."""
    base = Path(base).with_suffix("")
    png, svg = base.with_name(base.name + ".png"), base.with_name(base.name + ".svg")
    head = png.read_bytes()[:24]
    assert head[:8] == PNG_MAGIC and head[12:16] == b"IHDR", f"{png}: not a PNG"
    width, height = struct.unpack(">II", head[16:24])
    assert width >= 400 and height >= 200, f"{png}: {width} x {height} px"
    found = svg_texts(svg)
    missing = [t for t in texts if t not in found]
    assert not missing, f"{svg}: no text {missing}; it has:\n{found}"
    return found
