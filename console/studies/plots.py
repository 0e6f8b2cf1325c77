"""Small PNG chart helpers for the experiment figures (Pillow only, drawn the way
console/studies/analysis.py's write_amplification_plot draws: an ImageDraw canvas, the default bitmap
font, data mapped to pixels by hand). Time series panels and violin/box plots; nothing else.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

__all__ = ["COLOURS", "Canvas", "Panel", "nice_ticks"]

COLOURS = {
    "black": (20, 20, 20),
    "grey": (150, 150, 150),
    "blue": (30, 90, 220),
    "orange": (235, 130, 20),
    "red": (210, 40, 40),
    "green": (30, 150, 60),
    "purple": (130, 60, 180),
    "brown": (140, 90, 50),
}
GRID = (228, 228, 228)


def nice_ticks(lo: float, hi: float, n: int = 5) -> list[float]:
    """About n round tick values covering [lo, hi]."""
    if not (math.isfinite(lo) and math.isfinite(hi)) or hi <= lo:
        return [lo]
    raw = (hi - lo) / max(1, n)
    mag = 10.0 ** math.floor(math.log10(raw))
    step = next(m * mag for m in (1.0, 2.0, 2.5, 5.0, 10.0) if m * mag >= raw)
    first = math.ceil(lo / step - 1e-9) * step
    out = []
    v = first
    while v <= hi + 1e-9 * step:
        out.append(0.0 if abs(v) < 1e-12 * step else v)
        v += step
    return out


def _fmt(v: float) -> str:
    return f"{v:g}" if abs(v) >= 1e-3 or v == 0 else f"{v:.1e}"


def _limits(values: Sequence[np.ndarray], pad: float = 0.05) -> tuple[float, float]:
    finite = [np.asarray(v, float)[np.isfinite(v)] for v in values]
    finite = [v for v in finite if v.size]
    if not finite:
        return 0.0, 1.0
    lo = min(float(v.min()) for v in finite)
    hi = max(float(v.max()) for v in finite)
    if hi - lo < 1e-12:
        lo, hi = lo - 0.5, hi + 0.5
    span = hi - lo
    return lo - pad * span, hi + pad * span


@dataclass
class Panel:
    """One chart area of a Canvas: data limits, pixel box, labels."""

    canvas: "Canvas"
    x0: float
    y0: float
    w: float
    h: float
    title: str = ""
    xlabel: str = ""
    ylabel: str = ""
    xlim: tuple[float, float] = (0.0, 1.0)
    ylim: tuple[float, float] = (0.0, 1.0)
    legend: list[tuple[str, tuple[int, int, int]]] = field(default_factory=list)

    def px(self, x: Any, y: Any) -> tuple[np.ndarray, np.ndarray]:
        (a, b), (c, d) = self.xlim, self.ylim
        u = self.x0 + (np.asarray(x, float) - a) / (b - a) * self.w
        v = self.y0 + (d - np.asarray(y, float)) / (d - c) * self.h
        return u, v

    def frame(self, xticks: bool = True) -> None:
        """Grid, ticks, box and labels (draw the data after this)."""
        draw, font = self.canvas.draw, self.canvas.font
        for t in nice_ticks(*self.ylim):
            _, gy = self.px(self.xlim[0], t)
            draw.line([self.x0, float(gy), self.x0 + self.w, float(gy)], fill=GRID)
            draw.text((self.x0 - 6 * len(_fmt(t)) - 4, float(gy) - 6), _fmt(t), fill="black", font=font)
        if xticks:
            for t in nice_ticks(*self.xlim):
                gx, _ = self.px(t, self.ylim[0])
                draw.line([float(gx), self.y0, float(gx), self.y0 + self.h], fill=GRID)
                draw.text((float(gx) - 3 * len(_fmt(t)), self.y0 + self.h + 3), _fmt(t), fill="black", font=font)
        draw.rectangle([self.x0, self.y0, self.x0 + self.w, self.y0 + self.h], outline="black")
        if self.title:
            draw.text((self.x0, self.y0 - 14), self.title, fill="black", font=font)
        if self.xlabel:
            draw.text((self.x0 + self.w / 2 - 3 * len(self.xlabel), self.y0 + self.h + 16), self.xlabel,
                      fill="black", font=font)
        if self.ylabel:
            draw.text((self.x0 + 4, self.y0 + 3), self.ylabel, fill="black", font=font)

    def line(self, x: np.ndarray, y: np.ndarray, colour: tuple[int, int, int], width: int = 1,
             label: str = "", dashed: bool = False) -> None:
        """A polyline (NaN breaks it), clipped to the panel."""
        u, v = self.px(x, y)
        v = np.clip(v, self.y0, self.y0 + self.h)
        ok = np.isfinite(u) & np.isfinite(v) & (u >= self.x0 - 1) & (u <= self.x0 + self.w + 1)
        draw = self.canvas.draw
        start = 0
        n = len(u)
        while start < n:
            while start < n and not ok[start]:
                start += 1
            end = start
            while end < n and ok[end]:
                end += 1
            pts = list(zip(u[start:end].tolist(), v[start:end].tolist()))
            if dashed:
                for k in range(0, len(pts) - 1, 6):
                    seg = pts[k: k + 4]
                    if len(seg) > 1:
                        draw.line(seg, fill=colour, width=width)
            elif len(pts) > 1:
                draw.line(pts, fill=colour, width=width)
            start = end
        if label:
            self.legend.append((label, colour))

    def draw_legend(self, where: str = "top-right") -> None:
        draw, font = self.canvas.draw, self.canvas.font
        if not self.legend:
            return
        width = 26 + 6 * max(len(s) for s, _ in self.legend)
        x = self.x0 + self.w - width - 4 if where == "top-right" else self.x0 + 6
        y = self.y0 + 4
        draw.rectangle([x - 3, y - 2, x + width, y + 12 * len(self.legend) + 1], fill="white", outline=GRID)
        for label, colour in self.legend:
            draw.line([x, y + 6, x + 16, y + 6], fill=colour, width=3)
            draw.text((x + 20, y), label, fill="black", font=font)
            y += 12

    def violins(self, groups: Sequence[np.ndarray], labels: Sequence[str],
                colours: Sequence[tuple[int, int, int]], bins: int = 80) -> None:
        """One violin per group (a Gaussian kernel density, mirrored) with its median (white dot),
        quartile box and the 1st-99th percentile whiskers. xlim is set to the group slots."""
        draw, font = self.canvas.draw, self.canvas.font
        k = len(groups)
        self.xlim = (0.0, float(k))
        slot = self.w / max(1, k)
        for i, (data, label, colour) in enumerate(zip(groups, labels, colours)):
            d = np.asarray(data, float)
            d = d[np.isfinite(d)]
            cx = self.x0 + (i + 0.5) * slot
            draw.text((cx - 3 * len(label), self.y0 + self.h + 4), label, fill="black", font=font)
            if d.size < 2:
                continue
            lo, hi = max(self.ylim[0], float(d.min())), min(self.ylim[1], float(d.max()))
            grid = np.linspace(lo, hi, bins)
            sd = float(np.std(d))
            bw = 1.06 * sd * d.size ** (-0.2) if sd > 0 else 1e-3
            sample = d if d.size <= 4000 else d[np.linspace(0, d.size - 1, 4000).astype(int)]
            dens = np.exp(-0.5 * ((grid[:, None] - sample[None, :]) / bw) ** 2).sum(axis=1)
            dens /= dens.max() if dens.max() > 0 else 1.0
            half = 0.42 * slot * dens
            _, ys = self.px(0.0, grid)
            poly = list(zip((cx - half).tolist(), ys.tolist())) + list(zip((cx + half)[::-1].tolist(), ys[::-1].tolist()))
            light = tuple(int(c + 0.55 * (255 - c)) for c in colour)
            draw.polygon(poly, fill=light, outline=colour)
            q1, med, q3, p1, p99 = np.percentile(d, [25, 50, 75, 1, 99])
            _, (y1, ym, y3, yl, yh) = self.px(0.0, np.array([q1, med, q3, p1, p99]))
            draw.line([cx, float(yl), cx, float(yh)], fill=colour, width=1)
            draw.rectangle([cx - 4, float(y3), cx + 4, float(y1)], fill=colour)
            draw.ellipse([cx - 3, float(ym) - 3, cx + 3, float(ym) + 3], fill="white", outline=colour)
            draw.text((cx + 7, float(ym) - 6), f"{med:.1f}", fill="black", font=font)


class Canvas:
    """A white PNG canvas with a title block, holding panels."""

    def __init__(self, width: int, height: int, title: str = "", subtitle: str = "") -> None:
        from PIL import Image, ImageDraw, ImageFont  # Pillow comes with viser (through imageio)

        self.img = Image.new("RGB", (width, height), "white")
        self.draw = ImageDraw.Draw(self.img)
        self.font = ImageFont.load_default()
        if title:
            self.draw.text((16, 8), title, fill="black", font=self.font)
        if subtitle:
            self.draw.text((16, 22), subtitle, fill=(80, 80, 80), font=self.font)

    def panel(self, x0: float, y0: float, w: float, h: float, **kw: Any) -> Panel:
        return Panel(self, x0, y0, w, h, **kw)

    def save(self, path: Path | str) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        self.img.save(path, format="PNG")
        return path


def auto_limits(values: Sequence[np.ndarray], pad: float = 0.05) -> tuple[float, float]:
    """Data limits covering every finite value, padded by `pad` of the span."""
    return _limits(values, pad)


__all__ += ["auto_limits"]
