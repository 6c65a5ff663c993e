"""G_D samples from the maps an agent builds: the agent runs episodes in training scenes and
every G_D decision it makes (its topological map and the goal's feature) is kept, labelled
with the true geodesic distance of each node to the goal.

G_D trained on video sub-graphs ranks the frontier of the maps the agent builds at 1.7x
chance whatever changes in its video training (docs/results.md, thirteenth pass): the
agent's maps (single frames at G_EA spots, many nodes, goals 5-10 m away) are not the
videos' sub-graphs. These samples are the agent's own, on the states its G_D leads it to
(as DAgger's), and train or fine-tune G_D (`nrns.data.datamodules.AgentMapData`).

`collect_agent_maps` is an evaluation whose agent's G_D is wrapped in a `RecordedDistance`:
one file per episode, ``OUT/maps/<episode_id>.npz`` (written when the episode ends), and a
journal ``OUT/episodes.jsonl`` of finished episodes (a rerun resumes; ``OUT/agent_maps.json``
refuses other settings). A file holds, for the episode's decisions d, the nodes' poses,
explored flags, rows into one table of the explored nodes' features, the edges and the
true distances, concatenated (``node_ptr``, ``edge_ptr`` say where each decision's lie):
a node's feature is stored once, however many decisions see it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from nrns.agent.modules import DistanceModule, OracleDistance
from nrns.agent.nrns_agent import NRNSAgentSpec
from nrns.agent.topomap import TopologicalMap
from nrns.data.graphs import graph_arrays
from nrns.data.npz import NpzLayout, read_npz, write_npz
from nrns.data.samples import DistanceSample
from nrns.errors import GraphError

MAPS = "maps"
JOURNAL = "episodes.jsonl"
SETTINGS = "agent_maps.json"
ARRAYS = ("pose", "explored", "feature_row", "distance", "edges", "node_ptr", "edge_ptr", "features", "goal")


@dataclass
class EpisodeMaps:
    """The G_D decisions of one episode, as the file holds them."""

    pose: np.ndarray  # (nodes, 3) float32: x, y, heading of every decision's nodes, side by side
    explored: np.ndarray  # (nodes,) bool
    feature_row: np.ndarray  # (nodes,) int32: row in ``features``, -1 on unexplored nodes
    distance: np.ndarray  # (nodes,) float32: true geodesic metres to the goal; inf off the navigable floor
    edges: np.ndarray  # (edges, 2) int32: node numbers within the decision, a < b
    node_ptr: np.ndarray  # (decisions + 1,) int64
    edge_ptr: np.ndarray  # (decisions + 1,) int64
    features: np.ndarray  # (rows, feature_dim) float32
    goal: np.ndarray  # (feature_dim,) float32

    @property
    def decisions(self) -> int:
        return len(self.node_ptr) - 1

    def save(self, path: Path) -> None:
        write_npz(path, {name: getattr(self, name) for name in ARRAYS})

    @classmethod
    def load(cls, path: Path) -> "EpisodeMaps":
        """The file's maps, every field checked (`GraphError` naming the file and field)."""
        arrays = read_npz(path, GraphError, ARRAYS)
        missing = [name for name in ARRAYS if name not in arrays]
        if missing:
            raise GraphError(f"{path}: field {missing[0]} is missing: not an agent-map file of `nrns data agent-maps`")
        maps = cls(**arrays)
        maps._check(path)
        return maps

    @classmethod
    def reread(cls, layout: NpzLayout) -> "EpisodeMaps":
        """A file read again through its `npz_layout`, after `load` checked it (one pread,
        each member against its CRC): what training does per batch."""
        return cls(**layout.read())

    def _check(self, path: Path) -> None:
        nodes, edges = int(self.node_ptr[-1]), int(self.edge_ptr[-1])
        expected = {
            "pose": (nodes, 3),
            "explored": (nodes,),
            "feature_row": (nodes,),
            "distance": (nodes,),
            "edges": (edges, 2),
            "edge_ptr": (len(self.node_ptr),),
            "features": (len(self.features), len(self.goal)),
        }
        for name, shape in expected.items():
            if getattr(self, name).shape != shape:
                raise GraphError(f"{path}: field {name} has shape {getattr(self, name).shape}, expected {shape}")
        if np.any(np.diff(self.node_ptr) < 0) or np.any(np.diff(self.edge_ptr) < 0):
            raise GraphError(f"{path}: field node_ptr or edge_ptr decreases, expected offsets")
        rows = self.feature_row[self.explored]
        if rows.size and (rows.min() < 0 or rows.max() >= len(self.features)):
            raise GraphError(f"{path}: field feature_row points outside features ({len(self.features)} rows)")

    def frontier(self, decision: int) -> np.ndarray:
        """Decision ``decision``'s frontier: its unexplored nodes on the navigable floor."""
        nodes = slice(self.node_ptr[decision], self.node_ptr[decision + 1])
        return ~self.explored[nodes] & np.isfinite(self.distance[nodes])

    def sample(self, decision: int) -> DistanceSample:
        """Decision ``decision`` as a G_D sample: its frontier is the unexplored nodes on the
        navigable floor (all of them G_EA spots)."""
        nodes = slice(self.node_ptr[decision], self.node_ptr[decision + 1])
        pose, explored, rows = self.pose[nodes], self.explored[nodes], self.feature_row[nodes]
        features = np.zeros((len(rows), self.features.shape[1]), dtype=np.float32)
        features[explored] = self.features[rows[explored]]
        edges = self.edges[self.edge_ptr[decision] : self.edge_ptr[decision + 1]]
        arrays = graph_arrays(pose, features, explored, {tuple(e) for e in edges.tolist()})
        distance, frontier = self.distance[nodes], self.frontier(decision)
        return DistanceSample(
            **arrays,
            goal=self.goal,
            frontier=frontier,
            spot=frontier.copy(),
            distance=np.where(np.isfinite(distance), distance, 0.0).astype(np.float32),
        )


class MapRecorder:
    """Builds an `EpisodeMaps` decision by decision."""

    def __init__(self):
        self.rows: dict[int, int] = {}  # id of a node's feature array -> its row
        self.features: list[np.ndarray] = []
        self.decisions: list[tuple] = []
        self.goal: np.ndarray | None = None

    def add(self, topomap: TopologicalMap, goal_feature: np.ndarray, true: np.ndarray) -> None:
        rows = []
        for node in topomap.nodes:
            if not node.explored or node.feature is None:
                rows.append(-1)
                continue
            if id(node.feature) not in self.rows:
                self.rows[id(node.feature)] = len(self.features)
                self.features.append(node.feature)
            rows.append(self.rows[id(node.feature)])
        pose = np.array([[n.pose.x, n.pose.y, n.pose.heading] for n in topomap.nodes], dtype=np.float32)
        edges = np.array(sorted(topomap.edges), dtype=np.int32).reshape(-1, 2)
        self.decisions.append((pose, topomap.explored, np.array(rows, dtype=np.int32), true.astype(np.float32), edges))
        self.goal = np.asarray(goal_feature, dtype=np.float32)

    def maps(self) -> EpisodeMaps:
        def joined(index: int, dtype, shape) -> np.ndarray:
            parts = [decision[index] for decision in self.decisions]
            return np.concatenate(parts).astype(dtype) if parts else np.zeros(shape, dtype=dtype)

        nodes = [len(d[0]) for d in self.decisions]
        edges = [len(d[4]) for d in self.decisions]
        feature_dim = 0 if self.goal is None else len(self.goal)
        features = np.stack(self.features) if self.features else np.zeros((0, feature_dim), np.float32)
        return EpisodeMaps(
            pose=joined(0, np.float32, (0, 3)),
            explored=joined(1, bool, (0,)),
            feature_row=joined(2, np.int32, (0,)),
            distance=joined(3, np.float32, (0,)),
            edges=joined(4, np.int32, (0, 2)),
            node_ptr=np.concatenate([[0], np.cumsum(nodes)]).astype(np.int64),
            edge_ptr=np.concatenate([[0], np.cumsum(edges)]).astype(np.int64),
            features=features.astype(np.float32),
            goal=self.goal if self.goal is not None else np.zeros(0, np.float32),
        )


class RecordedDistance(DistanceModule):
    """The driver's G_D, with every decision kept (with the true distances) in ``recorder``,
    a fresh `MapRecorder` per episode. It drives as the driver does: the agent's behaviour,
    and so the maps, are the driver's."""

    needs_truth = True
    needs_features = True

    def __init__(self, driver: DistanceModule):
        self.driver = driver
        self.recorder = MapRecorder()

    @property
    def kind(self) -> str:
        return self.driver.kind

    def checkpoints(self) -> dict[str, Path | None]:
        return self.driver.checkpoints()

    def check(self, key: str) -> None:
        self.driver.check(key)

    def build(self, context):
        drive = self.driver.build(context)
        truth = OracleDistance().build(context)
        self.recorder = MapRecorder()

        def distance(topomap: TopologicalMap, goal_feature) -> np.ndarray:
            predicted = drive(topomap, goal_feature)
            self.recorder.add(topomap, goal_feature, truth(topomap, goal_feature))
            return predicted

        return distance


_worker: dict = {}


def _init_collector(world, spec: NRNSAgentSpec, evaluation, out: Path) -> None:
    from nrns.eval.runner import _init_worker

    _init_worker(world, spec, evaluation)
    _worker["out"] = Path(out)


def _collect(episode) -> dict:
    """One episode: run it, write its maps, return its journal record (the evaluation's
    metrics, so that the journal reads as an evaluation's)."""
    from nrns.eval import runner

    (record,) = runner._run((episode,))
    maps = runner._worker["spec"].distance.recorder.maps()
    maps.save(_worker["out"] / MAPS / f"{episode.episode_id}.npz")
    return {
        "episode_id": episode.episode_id,
        "scene_id": episode.scene_id,
        "metrics": record["metrics"],
        "decisions": maps.decisions,
        "seconds": record["seconds"],
    }


def collect_agent_maps(world, agent: NRNSAgentSpec, evaluation, out: Path, workers: int | None = None) -> list[dict]:
    """Run ``agent`` over the episodes of ``evaluation`` and keep its G_D decisions in
    ``out`` (see the module); returns the journal's records, in episode order."""
    from tqdm import tqdm

    from nrns.eval.runner import evaluation_settings, finished_records, select_episodes
    from nrns.journal import run_journaled
    from nrns.runinfo import check_or_write_settings

    out = Path(out)
    episodes = select_episodes(evaluation)
    agent.check("agent")
    spec = agent.with_settings(distance=RecordedDistance(agent.distance))
    journal = out / JOURNAL
    done = finished_records(journal)
    check_or_write_settings(out / SETTINGS, evaluation_settings(world, agent, evaluation), "agent maps")
    (out / MAPS).mkdir(parents=True, exist_ok=True)
    pending = [e for e in episodes if e.episode_id not in done or not (out / MAPS / f"{e.episode_id}.npz").is_file()]
    bar = tqdm(total=len(episodes), initial=len(episodes) - len(pending), unit="episode", desc=f"maps -> {out}")

    def finished(record: dict) -> None:
        done[record["episode_id"]] = record
        bar.update(1)

    run_journaled(journal, pending, _collect, workers, _init_collector, (world, spec, evaluation, out), finished)
    bar.close()
    return [done[e.episode_id] for e in episodes]
