"""`HabitatSimulator`: the `Simulator` protocol on habitat-sim's Python API.

Written against habitat-sim 0.3.3 (and checked against 0.3.4's changes) from its source; it
could not be run where it was written (habitat-sim has no wheels on PyPI). ``nrns sim check``
runs the backend conformance suite on a user's machine. Source lines relied on:

- Frames: y up, the agent facing -z (``src/esp/geo/Geo.h``, ``ESP_UP``/``ESP_FRONT``);
  rotations are numpy-quaternion, built from (x, y, z, w) by ``quat_from_coeffs``
  (``habitat_sim/utils/common.py``); conversions in `nrns.geometry`.
- A step: habitat's ``Simulator.step`` moves the body by the action's actuation and passes
  the move through ``Simulator.step_filter`` (``habitat_sim/simulator.py``), which is
  ``pathfinder.try_step`` with ``allow_sliding`` and ``try_step_no_sliding`` without; the
  move collided when the filter shortened it (``ObjectControls.action`` in
  ``habitat_sim/agent/controls/object_controls.py``: squared lengths, moved + 1e-5 < wanted;
  with sliding off, 0.3.4's Recast moves the agent up to the wall where 0.3.3 leaves it in
  place: here a blocked move does not move, as in the embedded world). This backend
  applies the same filter to the nominal motion plus nrns's actuation noise
  (`nrns.sim.motion`), so that noise is the same model in both worlds; habitat-lab's
  ``VelocityAction`` (``habitat/tasks/nav/nav.py``) moves its agent the same way.
- Depth is planar z-depth in metres, 0 where nothing was hit (``src/esp/gfx/RenderTarget.cpp``);
  sensor buffers come flipped, hence the contiguous copies (``Sensor.get_observation``).
- ``pathfinder.find_path`` leaves ``geodesic_distance`` at inf when there is no path
  (``src/esp/nav/PathFinder.cpp``, ``findPathSetup``); ``get_topdown_view`` rows run along
  +z from the bounds' minimum (``getTopDownView``).
- ``GreedyGeodesicFollower.next_action_along`` reads the agent's current state, so it steers
  a noisy agent closed loop, and returns ``stop_key`` within ``goal_radius``
  (``habitat_sim/nav/greedy_geodesic_follower.py``, ``src/esp/nav/GreedyFollower.cpp``).
- A scene whose navmesh was baked for another agent is rebuilt for this one when
  ``SimulatorConfiguration.navmesh_settings`` differ (``src/esp/sim/Simulator.cpp``), so a
  published navmesh is rebuilt for nrns's agent (radius 0.18 m, rounded up to the navmesh's
  0.05 m cells): geodesic distances can differ slightly from those of published episodes.

Poses here are planar: every position is on one floor of the scene (``habitat.floor_height``,
or that of its largest navigable island).
"""

from __future__ import annotations

import math

import numpy as np

from nrns.errors import ConfigError
from nrns.geometry import (
    Pose2,
    compose,
    from_habitat_position,
    habitat_rotation_to_heading,
    habitat_topdown_to_grid,
    heading_to_habitat_rotation,
    relative_pose,
    to_habitat_position,
)
from nrns.sim.config import WorldConfig
from nrns.sim.habitat.scenes import scene_lists
from nrns.sim.motion import actuation_noise, add_motions, nominal_motion, sensor_noise
from nrns.sim.navmap import NavMap
from nrns.sim.protocol import Action, Observation

ODOMETRY_START = Pose2(0.0, 0.0, 0.0)
COLLISION_EPS = 1e-5  # habitat-sim's ObjectControls: a move whose squared length the filter shortened by more
GOAL_RADIUS = 0.25  # the embedded world's follower stops this close (nrns.sim.follower)
HABITAT_ACTIONS = {Action.FORWARD: "move_forward", Action.TURN_LEFT: "turn_left", Action.TURN_RIGHT: "turn_right"}
INSTALL = "conda install habitat-sim=0.3.3 withbullet headless -c conda-forge -c aihabitat (README, Habitat)"


def import_habitat_sim():
    """habitat-sim (with the submodules used here, which its package does not import), or a
    `ConfigError` that says how to install it."""
    try:
        import habitat_sim
        import habitat_sim.errors
        import habitat_sim.utils.common
    except ImportError as error:
        raise ConfigError(
            f"world.habitat needs habitat-sim, which does not import here ({error}); {INSTALL}"
        ) from error
    return habitat_sim


class HabitatSimulator:
    """`Simulator` over habitat-sim scenes named by id (``Cantwell``, ``17DRP5sb8fy``)."""

    def __init__(self, world: WorldConfig):
        if world.habitat is None:
            raise ConfigError("world.habitat is not set: the Habitat backend needs its scene settings")
        self.world = world
        self.config = world.habitat
        self._hs = import_habitat_sim()
        self._splits = scene_lists(self.config.scenes)
        self._sim = None
        self._scene: str | None = None
        self._floor = 0.0
        self._navmap: NavMap | None = None
        self._follower = None
        self._placed = False
        self._odometry = ODOMETRY_START
        self._rng = np.random.default_rng(0)

    # ------------------------------------------------------------------ scenes
    def scene_ids(self, split: str) -> list[str]:
        if split not in self._splits:
            raise ValueError(f"unknown split {split!r}; expected train, val or test")
        return list(self._splits[split])

    def _configuration(self, scene: str):
        import magnum as mn  # habitat-sim's own dependency

        hs, camera, agent = self._hs, self.world.camera, self.world.agent
        path = self.config.scene_root / self.config.scene_path.format(scene=scene)
        if not path.is_file():
            raise ConfigError(f"{path}: no scene file for {scene!r} (world.habitat.scene_root and scene_path)")
        sim_cfg = hs.SimulatorConfiguration()
        sim_cfg.scene_id = str(path)
        if self.config.scene_dataset_config is not None:
            sim_cfg.scene_dataset_config_file = str(self.config.scene_root / self.config.scene_dataset_config)
        sim_cfg.allow_sliding = agent.allow_sliding
        sim_cfg.gpu_device_id = self.config.gpu_device_id
        sim_cfg.enable_physics = False
        navmesh = hs.nav.NavMeshSettings()
        navmesh.set_defaults()
        navmesh.agent_radius = agent.radius
        navmesh.agent_height = camera.sensor_height
        sim_cfg.navmesh_settings = navmesh
        sensors = []
        for uuid, kind in (("rgb", hs.SensorType.COLOR), ("depth", hs.SensorType.DEPTH)):
            spec = hs.CameraSensorSpec()
            spec.uuid = uuid
            spec.sensor_type = kind
            spec.sensor_subtype = hs.SensorSubType.PINHOLE
            spec.resolution = mn.Vector2i([camera.height, camera.width])  # rows first (VisualSensor.h)
            spec.position = mn.Vector3(0.0, camera.sensor_height, 0.0)
            spec.hfov = camera.hfov_deg  # degrees (as habitat_sim/utils/settings.py sets it)
            sensors.append(spec)
        actuation = {
            Action.FORWARD: agent.forward_step,
            Action.TURN_LEFT: agent.turn_deg,
            Action.TURN_RIGHT: agent.turn_deg,
        }
        actions = {
            name: hs.agent.ActionSpec(name, hs.agent.ActuationSpec(amount=actuation[action]))
            for action, name in HABITAT_ACTIONS.items()
        }
        agent_cfg = hs.agent.AgentConfiguration(
            height=camera.sensor_height, radius=agent.radius, sensor_specifications=sensors, action_space=actions
        )
        return hs.Configuration(sim_cfg, [agent_cfg])

    def load(self, scene: str) -> str:
        """Open ``scene`` (a new simulator the first time, ``reconfigure`` after)."""
        if scene == self._scene:
            return scene
        configuration = self._configuration(scene)
        if self._sim is None:
            self._sim = self._hs.Simulator(configuration)
        else:
            self._sim.reconfigure(configuration)
        if not self._sim.pathfinder.is_loaded:
            raise ConfigError(f"scene {scene!r} has no navigation mesh (habitat-sim could not load or build one)")
        self._scene, self._navmap, self._follower, self._placed = scene, None, None, False
        self._floor = self._floor_height()
        return scene

    def _floor_height(self) -> float:
        if self.config.floor_height is not None:
            return float(self.config.floor_height)
        pathfinder = self._sim.pathfinder
        largest = max(range(pathfinder.num_islands), key=pathfinder.island_area)
        pathfinder.seed(0)
        point = np.asarray(pathfinder.get_random_navigable_point(max_tries=1000, island_index=largest))
        if not np.isfinite(point).all():  # NaN after max_tries failures (PathFinder.cpp)
            raise ConfigError(f"scene {self._scene!r}: no navigable point found; set world.habitat.floor_height")
        return float(point[1])

    # ----------------------------------------------------------------- frames
    def _lifted(self, point) -> np.ndarray:
        """Habitat's position of a planar point on the floor."""
        return np.array(to_habitat_position(point[0], point[1], self._floor), dtype=np.float32)

    def _standing(self, point) -> np.ndarray:
        """The position of a planar point at the navmesh's height there (the floor's where
        the navmesh is not under it: ``snap_point`` returns the nearest point within a 2 m
        box, PathFinder.cpp ``polyPickExt``, whose x and z must not replace ours)."""
        lifted = self._lifted(point)
        snapped = np.asarray(self._sim.pathfinder.snap_point(lifted), dtype=np.float32)
        if np.isfinite(snapped).all() and np.hypot(*(snapped - lifted)[[0, 2]]) < 0.01:
            lifted[1] = snapped[1]
        return lifted

    def _agent(self):
        return self._sim.get_agent(0)

    def _place(self, position: np.ndarray, heading: float) -> None:
        rotation = self._hs.utils.common.quat_from_coeffs(heading_to_habitat_rotation(heading))
        self._agent().set_state(self._hs.AgentState(position, rotation))

    def _images(self) -> tuple[np.ndarray, np.ndarray]:
        observed = self._sim.get_sensor_observations()
        rgb = np.ascontiguousarray(np.asarray(observed["rgb"])[..., :3])
        return rgb, np.ascontiguousarray(np.asarray(observed["depth"], dtype=np.float32))

    # ----------------------------------------------------------------- episodes
    def reset(self, scene: str, pose: Pose2 | None = None, seed: int = 0) -> Observation:
        self.load(scene)
        self._rng = np.random.default_rng(seed)
        if pose is None:
            pose = Pose2(*self.sample_navigable_point(self._rng), self._rng.uniform(-math.pi, math.pi))
        elif not self.is_navigable(pose.xy):
            raise ValueError(f"start pose {pose} is not navigable in {scene}")
        self._place(self._standing(pose.xy), pose.heading)
        self._placed = True
        self._odometry = ODOMETRY_START
        if self._follower is not None:
            self._follower.reset()  # its thrashing memory is kept while the goal stays the same
        return self._observe(False)

    def step(self, action: Action | int | str) -> Observation:
        if not self._placed:
            raise RuntimeError("step() called before reset()")
        action = Action.parse(action)
        agent = self.world.agent
        commanded = add_motions(nominal_motion(action, agent), actuation_noise(action, self.world.noise, self._rng))
        previous = self.true_pose
        target = compose(previous, commanded)
        start = np.asarray(self._agent().get_state().position, dtype=np.float32)
        wanted = np.array(to_habitat_position(target.x, target.y, float(start[1])), dtype=np.float32)
        pathfinder = self._sim.pathfinder
        filtered = pathfinder.try_step if agent.allow_sliding else pathfinder.try_step_no_sliding
        reached = np.asarray(filtered(start, wanted), dtype=np.float32)
        collided = bool(np.sum((reached - start) ** 2) + COLLISION_EPS < np.sum((wanted - start) ** 2))
        if collided and not agent.allow_sliding:
            reached = start  # the protocol's step without sliding: a blocked move does not move
        self._place(reached, target.heading)
        measured = add_motions(relative_pose(previous, self.true_pose), sensor_noise(self.world.noise, self._rng))
        if action != Action.STOP:
            self._odometry = compose(self._odometry, measured)
        return self._observe(collided)

    def _observe(self, collided: bool) -> Observation:
        rgb, depth = self._images()
        return Observation(rgb=rgb, depth=depth, odometry=self._odometry, collided=collided)

    def render(self, pose: Pose2) -> tuple[np.ndarray, np.ndarray]:
        """The views from ``pose``; the agent is put back where it was (as habitat-lab's
        ``get_observations_at`` does)."""
        saved = self._agent().get_state() if self._placed else None
        self._place(self._standing(pose.xy), pose.heading)
        images = self._images()
        if saved is not None:
            self._agent().set_state(saved)
        return images

    # ------------------------------------------------------------- ground truth
    @property
    def true_pose(self) -> Pose2:
        if not self._placed:
            raise RuntimeError("true_pose read before reset()")
        state = self._agent().get_state()
        x, y = from_habitat_position(state.position)
        rotation = self._hs.utils.common.quat_to_coeffs(state.rotation)
        return Pose2(float(x), float(y), habitat_rotation_to_heading(rotation))

    def geodesic_distance(self, a: np.ndarray, b: np.ndarray) -> float:
        if not (self.is_navigable(a) and self.is_navigable(b)):
            return float("inf")
        path = self._hs.ShortestPath()
        path.requested_start = self._lifted(a)
        path.requested_end = self._lifted(b)
        if not self._sim.pathfinder.find_path(path):
            return float("inf")
        return float(path.geodesic_distance)

    def is_navigable(self, point: np.ndarray) -> bool:
        return bool(self._sim.pathfinder.is_navigable(self._lifted(point)))

    def navigation_map(self) -> NavMap:
        """The floor's top-down navigable cells; the navmesh already keeps the agent's
        radius from obstacles, so the map inflates them by nothing more."""
        if self._sim is None:
            raise RuntimeError("navigation_map read before load() or reset()")
        if self._navmap is None:
            size = self.world.cell_size
            lower, _ = self._sim.pathfinder.get_bounds()
            view = np.asarray(self._sim.pathfinder.get_topdown_view(size, self._floor))
            navigable, origin = habitat_topdown_to_grid(view, np.asarray(lower), size)
            self._navmap = NavMap(~navigable, origin, size, agent_radius=0.0)
        return self._navmap

    def sample_navigable_point(self, rng: np.random.Generator) -> np.ndarray:
        """A point of the navigation map's largest region (drawn with ``rng``, so seeded
        sampling repeats), that the navmesh also holds navigable."""
        for _ in range(1000):
            point = self.navigation_map().sample_point(rng)
            if self.is_navigable(point):
                return point
        raise RuntimeError(f"no navigable point of {self._scene} found on the floor at y = {self._floor}")

    def shortest_path_next_action(self, goal: np.ndarray) -> Action:
        """habitat-sim's greedy geodesic follower; ``stop`` near ``goal``, and where it finds
        no move (no path to the goal, or none that beats its collision cost:
        ``GreedyFollowerError``)."""
        if self._follower is None:
            self._follower = self._hs.nav.GreedyGeodesicFollower(
                self._sim.pathfinder,
                self._agent(),
                goal_radius=GOAL_RADIUS,
                stop_key=Action.STOP,
                forward_key=Action.FORWARD,
                left_key=Action.TURN_LEFT,
                right_key=Action.TURN_RIGHT,
            )
        try:
            return Action(self._follower.next_action_along(self._standing(goal)))
        except self._hs.errors.GreedyFollowerError:
            return Action.STOP

    def close(self) -> None:
        if self._sim is not None:
            self._sim.close()
        self._sim, self._scene, self._navmap, self._follower, self._placed = None, None, None, None, False
