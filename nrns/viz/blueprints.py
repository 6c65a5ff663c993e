"""Default blueprints, made in code: what a recording shows when it is opened."""

from __future__ import annotations

import numpy as np
import rerun.blueprint as rrb


def top_down_view(name: str, low: np.ndarray, high: np.ndarray) -> rrb.Spatial3DView:
    """The world view, looking straight down on the box ``low``..``high`` (x, y metres)
    with north (+y) up."""
    centre = (np.asarray(low, float) + np.asarray(high, float)) / 2
    height = 1.2 * float(np.max(np.asarray(high, float) - np.asarray(low, float))) + 1.0
    eye = rrb.EyeControls3D(
        position=[centre[0], centre[1] - 0.01, height], look_target=[centre[0], centre[1], 0.0], eye_up=[0.0, 0.0, 1.0]
    )
    return rrb.Spatial3DView(origin="world", name=name, eye_controls=eye)


def episode_blueprint(low: np.ndarray, high: np.ndarray) -> rrb.Blueprint:
    """Camera, depth and goal image on the left; the map, path and graph in the middle;
    metrics, the decision log and the episode's metadata on the right."""
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial2DView(origin="camera/rgb", name="RGB"),
                rrb.Spatial2DView(origin="camera/depth", name="Depth (m)"),
                rrb.Spatial2DView(origin="goal/rgb", name="Goal image"),
            ),
            top_down_view("Map, path, topological graph, G_EA, G_LP", low, high),
            rrb.Vertical(
                rrb.TimeSeriesView(origin="metrics", name="Metrics"),
                rrb.TextLogView(origin="log", name="Decisions"),
                rrb.TextDocumentView(origin="episode", name="Episode"),
            ),
            column_shares=[1.0, 2.0, 1.2],
        ),
        collapse_panels=True,
    )


def video_blueprint(low: np.ndarray, high: np.ndarray) -> rrb.Blueprint:
    """Frames on the left; trajectory, clusters and graph in the middle; the video's
    metadata and cluster index on the right."""
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial2DView(origin="camera/rgb", name="RGB"),
                rrb.Spatial2DView(origin="camera/depth", name="Depth (m)"),
            ),
            top_down_view("Trajectory, clusters, topological graph", low, high),
            rrb.Vertical(
                rrb.TextDocumentView(origin="video", name="Video"),
                rrb.TimeSeriesView(origin="metrics", name="Cluster of frame"),
            ),
            column_shares=[1.0, 2.0, 1.0],
        ),
        collapse_panels=True,
    )
