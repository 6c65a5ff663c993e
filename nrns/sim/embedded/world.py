"""The embedded world: procedural buildings, miniworld rendering, a navigation map,
seeded noise. Implements the `Simulator` protocol."""

from __future__ import annotations

import numpy as np

from nrns.geometry import Pose2, compose, relative_pose
from nrns.sim.config import WorldConfig
from nrns.sim.embedded.building import Building, generate_building, parse_scene_id, scene_id
from nrns.sim.embedded.rasterize import occupancy_grid
from nrns.sim.follower import next_action
from nrns.sim.motion import actuation_noise, add_motions, move, nominal_motion, sensor_noise
from nrns.sim.navmap import NavMap
from nrns.sim.protocol import Action, Observation

ODOMETRY_START = Pose2(0.0, 0.0, 0.0)
# Views an episode keeps: BC w/ ResNet + GRU, pressed against a wall or turning back and
# forth, renders 57% of its views from one of its last four poses.
RECENT_VIEWS = 8


class EmbeddedSimulator:
    """`Simulator` over procedural buildings. Scenes are ``<family>_<seed>`` ids, or a
    `Building` given directly (hand-made test worlds)."""

    def __init__(self, config: WorldConfig):
        from nrns.sim.embedded.render import Renderer

        self.config = config
        self.renderer = Renderer(config.camera)
        self.building: Building | None = None
        self.navmap: NavMap | None = None
        self._scene: str | None = None
        self._pose: Pose2 | None = None
        self._odometry = ODOMETRY_START
        self._rng = np.random.default_rng(0)
        self._recent: dict[tuple[float, float, float], tuple[np.ndarray, np.ndarray]] = {}

    # ------------------------------------------------------------------ scenes
    def scene_ids(self, split: str) -> list[str]:
        family = self.config.building.family
        return [scene_id(family, seed) for seed in self.config.splits.seeds(split)]

    def load(self, scene: str | Building) -> Building:
        """Generate (or take) the building, its navigation map, and hand it to the renderer."""
        if isinstance(scene, Building):
            building = scene
        else:
            family, seed = parse_scene_id(scene)
            if family != self.config.building.family:
                raise ValueError(f"scene {scene!r} is not of the configured family {self.config.building.family!r}")
            if self._scene == scene:
                return self.building
            building = generate_building(self.config.building, seed, self.config.agent.radius)
        if building is not self.building:
            occupied, origin = occupancy_grid(building, self.config.cell_size)
            self.navmap = NavMap(occupied, origin, self.config.cell_size, self.config.agent.radius)
            self.building = building
            self.renderer.load(building)
            self._recent = {}
        self._scene = None if isinstance(scene, Building) else scene
        return building

    def twin(self) -> EmbeddedSimulator:
        """Another simulator in the scene loaded here, with an episode of its own (pose,
        odometry, noise), sharing this one's building, navigation map and renderer: episodes
        of one scene side by side, the scene loaded once (`nrns.eval.runner.run_lockstep`)."""
        if self.building is None:
            raise RuntimeError("twin() called before load()")
        twin = EmbeddedSimulator(self.config)
        twin.renderer, twin.building, twin.navmap, twin._scene = self.renderer, self.building, self.navmap, self._scene
        return twin

    # ----------------------------------------------------------------- episodes
    def reset(self, scene: str | Building, pose: Pose2 | None = None, seed: int = 0) -> Observation:
        self.load(scene)
        self._rng = np.random.default_rng(seed)
        if pose is None:
            pose = Pose2(*self.navmap.sample_point(self._rng), self._rng.uniform(-np.pi, np.pi))
        elif not self.navmap.is_navigable(pose.xy):
            raise ValueError(f"start pose {pose} is not navigable in {self.building.scene_id}")
        self._pose = pose
        self._odometry = ODOMETRY_START
        self._recent = {}
        return self._observe(False)

    def step(self, action: Action | int | str) -> Observation:
        if self._pose is None:
            raise RuntimeError("step() called before reset()")
        action = Action.parse(action)
        agent = self.config.agent
        commanded = add_motions(nominal_motion(action, agent), actuation_noise(action, self.config.noise, self._rng))
        previous = self._pose
        self._pose, collided = move(self.navmap, previous, commanded, agent.allow_sliding)
        measured = add_motions(relative_pose(previous, self._pose), sensor_noise(self.config.noise, self._rng))
        if action != Action.STOP:
            self._odometry = compose(self._odometry, measured)
        return self._observe(collided)

    def _observe(self, collided: bool) -> Observation:
        rgb, depth = self._view(self._pose)
        return Observation(rgb=rgb, depth=depth, odometry=self._odometry, collided=collided)

    def _view(self, pose: Pose2) -> tuple[np.ndarray, np.ndarray]:
        """The view from ``pose``, rendered unless the episode was at exactly this pose
        within its last `RECENT_VIEWS` poses (the same pixels: rendering is deterministic;
        the arrays are shared, and no one changes an observation in place)."""
        key = (pose.x, pose.y, pose.heading)
        view = self._recent.pop(key, None)
        if view is None:
            view = self.renderer.render(pose)
        self._recent[key] = view
        if len(self._recent) > RECENT_VIEWS:
            del self._recent[next(iter(self._recent))]
        return view

    def render(self, pose: Pose2) -> tuple[np.ndarray, np.ndarray]:
        """RGB and depth seen from any pose (goal images, previews)."""
        return self.renderer.render(pose)

    # ------------------------------------------------------------- ground truth
    @property
    def true_pose(self) -> Pose2:
        if self._pose is None:
            raise RuntimeError("true_pose read before reset()")
        return self._pose

    def geodesic_distance(self, a: np.ndarray, b: np.ndarray) -> float:
        return self.navmap.geodesic_distance(np.asarray(a, float), np.asarray(b, float))

    def is_navigable(self, point: np.ndarray) -> bool:
        return self.navmap.is_navigable(np.asarray(point, float))

    def navigation_map(self) -> NavMap:
        if self.navmap is None:
            raise RuntimeError("navigation_map read before load() or reset()")
        return self.navmap

    def sample_navigable_point(self, rng: np.random.Generator) -> np.ndarray:
        return self.navmap.sample_point(rng)

    def shortest_path_next_action(self, goal: np.ndarray) -> Action:
        return next_action(self.navmap, self.true_pose, np.asarray(goal, float), self.config.agent)

    def close(self) -> None:
        self.building = None
        self.navmap = None
        self._scene = None
        self._pose = None
