"""Render one step of a recording to a PNG, from the logged data alone (for READMEs and
machines without a viewer): camera, depth and goal image; the top-down world view (scene
map, G_LP's local map, path, topological graph with predicted distances, G_EA rays, agent,
goal); the metrics, the latest decisions and the episode's metadata.

    python tools/render_recording.py RUN/recordings/EPISODE.rrd --out view.png [--step N]

Without ``--step`` the last step is drawn.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import cv2
import numpy as np
from PIL import Image, ImageDraw, ImageFont

from nrns.viz.readback import latest_at, recording_rows

PANEL = 240
WORLD = 720
TEXT = 460


def rgba(packed: int) -> tuple[int, int, int]:
    return (packed >> 24) & 255, (packed >> 16) & 255, (packed >> 8) & 255


def image_of(row: dict | None) -> np.ndarray | None:
    """RGB pixels of an EncodedImage or DepthImage row (depth through a colour map)."""
    if row is None:
        return None
    if "EncodedImage:blob" in row:
        return cv2.imdecode(np.array(row["EncodedImage:blob"][0], dtype=np.uint8), cv2.IMREAD_COLOR)[..., ::-1]
    if "DepthImage:buffer" in row:
        shape = row["DepthImage:format"][0]
        depth = (
            np.frombuffer(bytes(row["DepthImage:buffer"][0]), dtype=np.uint16).reshape(shape["height"], shape["width"])
            / row["DepthImage:meter"][0]
        )
        scaled = np.clip(depth / max(float(depth.max()), 1e-6) * 255, 0, 255).astype(np.uint8)
        return cv2.applyColorMap(scaled, cv2.COLORMAP_TURBO)[..., ::-1]
    return None


class TopDown:
    """World (x, y) metres to pixels of a square canvas covering the scene map."""

    def __init__(self, map_row: dict):
        shape, cell = map_row["GridMap:format"][0], map_row["GridMap:cell_size"][0]
        size = np.array([shape["width"], shape["height"]]) * cell
        span = float(size.max())
        self.low = np.array(map_row["GridMap:translation"][0][:2]) - (span - size) / 2  # centred
        self.scale = WORLD / span
        self.canvas = Image.new("RGB", (WORLD, WORLD), (40, 40, 48))
        self.draw = ImageDraw.Draw(self.canvas, "RGBA")

    def px(self, xy) -> list[tuple[float, float]]:
        xy = np.asarray(xy, dtype=float)
        xy = xy.reshape(-1, xy.shape[-1])[:, :2]
        p = (xy - self.low) * self.scale
        return [(float(x), float(WORLD - y)) for x, y in p]

    def grid(self, row: dict, palette: dict[int, tuple]) -> None:
        """A GridMap's cells, placed and turned as logged (the image's last row at its
        translation, as Rerun does), painted by value."""
        shape, cell = row["GridMap:format"][0], row["GridMap:cell_size"][0]
        cells = np.array(row["GridMap:data"][0], dtype=np.uint8).reshape(shape["height"], shape["width"])
        origin = np.array(row["GridMap:translation"][0][:2])
        angle = row["GridMap:rotation_axis_angle"][0]["angle"] if row.get("GridMap:rotation_axis_angle") else 0.0
        c, s = math.cos(angle), math.sin(angle)
        for value, color in palette.items():
            rows, cols = np.nonzero(cells == value)
            local = np.stack([(cols + 0.5) * cell, (shape["height"] - rows - 0.5) * cell], axis=1)
            world = origin + local @ np.array([[c, s], [-s, c]])
            half = max(1.0, cell * self.scale / 2)
            for x, y in self.px(world):
                self.draw.rectangle([x - half, y - half, x + half, y + half], fill=color)

    def lines(self, row: dict | None, width: int = 2) -> None:
        if row is None:
            return
        colors = row.get("LineStrips3D:colors") or [0xFFFFFFFF]
        for i, strip in enumerate(row["LineStrips3D:strips"]):
            color = rgba(colors[min(i, len(colors) - 1)])
            if len(strip) > 1:
                self.draw.line(self.px(strip), fill=color, width=width)

    def points(self, row: dict | None, radius: float, labels: bool = False) -> None:
        if row is None:
            return
        colors = row.get("Points3D:colors") or [0xFFFFFFFF]
        names = row.get("Points3D:labels") or []
        for i, (x, y) in enumerate(self.px(row["Points3D:positions"])):
            self.draw.ellipse(
                [x - radius, y - radius, x + radius, y + radius],
                fill=rgba(colors[min(i, len(colors) - 1)]),
                outline=(0, 0, 0),
            )
            if labels and i < len(names):
                self.draw.text((x + radius + 1, y - 6), names[i], fill=(255, 255, 255))

    def arrow(self, row: dict | None) -> None:
        if row is None:
            return
        origin, vector = np.array(row["Arrows3D:origins"][0]), np.array(row["Arrows3D:vectors"][0])
        (x0, y0), (x1, y1) = self.px([origin, origin + vector])
        self.draw.line([(x0, y0), (x1, y1)], fill=(250, 170, 20), width=4)
        self.draw.ellipse([x0 - 6, y0 - 6, x0 + 6, y0 + 6], fill=(250, 170, 20), outline=(0, 0, 0))


def render(path: Path, step: int | None) -> Image.Image:
    for timeline in ("step", "frame"):  # episodes, videos
        rows = recording_rows(path, timeline)
        steps = [r[timeline] for entity in rows.values() for r in entity if r[timeline] is not None]
        if steps:
            break
    step = max(steps) if step is None else step

    def at(entity: str) -> dict | None:
        return latest_at(rows, entity, step, timeline)

    sheet = Image.new("RGB", (PANEL * 4 // 3 + WORLD + TEXT, WORLD), (24, 24, 28))
    pen = ImageDraw.Draw(sheet)
    font = ImageFont.load_default()
    for i, (entity, title) in enumerate(
        (("/camera/rgb", "RGB"), ("/camera/depth", "depth"), ("/goal/rgb", "goal image"))
    ):
        pixels = image_of(at(entity))
        if pixels is not None:
            sheet.paste(Image.fromarray(pixels).resize((PANEL * 4 // 3, PANEL)), (0, i * PANEL))
        pen.text((4, i * PANEL + 4), title, fill=(255, 255, 0), font=font)

    world_map = at("/world/map")
    if world_map is not None:
        view = TopDown(world_map)
        view.grid(world_map, {0: (225, 225, 225), 50: (120, 120, 120), 100: (20, 20, 20)})
        local = at("/world/local/map")
        if local is not None:
            view.grid(local, {100: (200, 60, 60, 120), 60: (240, 160, 60, 70)})
        view.lines(at("/world/goal/success_radius"), 1)
        view.lines(at("/world/path"), 3)
        view.lines(at("/world/trajectory"), 2)
        view.points(at("/world/frames"), 2)
        view.lines(at("/world/graph/edges"), 1)
        view.lines(at("/world/local/path"), 2)
        view.lines(at("/world/gea"), 2)
        view.points(at("/world/graph/explored"), 5)
        view.points(at("/world/graph/unexplored"), 4, labels=True)
        view.points(at("/world/graph/subgoal"), 8, labels=True)
        view.points(at("/world/graph/current"), 8, labels=True)
        view.points(at("/world/goal"), 7, labels=True)
        view.arrow(at("/world/agent"))
        sheet.paste(view.canvas, (PANEL * 4 // 3, 0))
    pen.text((PANEL * 4 // 3 + 6, 4), f"top-down, {timeline} {step}", fill=(255, 255, 0), font=font)

    text = []
    for entity in ("/episode/info", "/video/info"):
        row = at(entity)
        if row is not None:
            text += row["TextDocument:text"][0].splitlines()
    text += ["", f"## metrics at this {timeline}"]
    for entity in sorted(e for e in rows if e.startswith("/metrics/")):
        row = at(entity)
        if row is not None:
            text.append(f"- {entity.removeprefix('/metrics/')}: {row['Scalars:scalars'][0]:.3f}")
    decisions = [r for r in rows.get("/log", []) if r[timeline] is not None and r[timeline] <= step][-6:]
    if decisions:
        text += ["", "## latest decisions", *[f"[{r[timeline]}] {r['TextLog:text'][0]}" for r in decisions]]
    result = at("/episode/result")
    if result is not None:
        text += ["", *result["TextDocument:text"][0].splitlines()]
    y, left = 6, PANEL * 4 // 3 + WORLD + 8
    for line in text:
        for piece in [line[i : i + 70] for i in range(0, max(len(line), 1), 70)]:
            pen.text((left, y), piece, fill=(230, 230, 230), font=font)
            y += 13
    return sheet


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("recording", type=Path)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--step", type=int, default=None)
    args = parser.parse_args()
    if not args.recording.is_file():
        parser.error(f"{args.recording}: no such recording")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    render(args.recording, args.step).save(args.out)
    print(f"{args.out}: step {args.step if args.step is not None else 'last'} of {args.recording}")


if __name__ == "__main__":
    main()
