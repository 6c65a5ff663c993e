"""Headless RGB-D rendering of a `Building` with miniworld (OpenGL through EGL).

miniworld draws the rooms, their textures and the static entities from one display list.
We render each view once into our own single-sample frame buffer with a 24-bit depth
buffer and read both colour and depth from that one pass; miniworld's own ``render_obs``
plus ``render_depth`` would draw the scene twice, multisampled, with 16-bit depth.
One miniworld world is shared per process (its display list and textures are global to
the GL context); switching buildings rebuilds it.
"""

from __future__ import annotations

import contextlib
import io
import math
from ctypes import POINTER, byref

import nrns.sim.embedded  # noqa: F401  (makes pyglet headless before miniworld loads)

# isort: split
import cv2
import numpy as np
import pyglet
from miniworld.entity import Box, Entity
from miniworld.miniworld import MiniWorldEnv
from miniworld.opengl import Texture
from miniworld.utils import get_file_path
from pyglet import gl

from nrns.geometry import Pose2, horizontal_to_vertical_fov
from nrns.sim.config import CameraConfig
from nrns.sim.embedded.building import Building, Part, Picture
from nrns.sim.embedded.catalog import ROOM_TYPES

# The near and far planes miniworld's render_obs projects with; depth is linearised with them.
Z_NEAR = 0.04
Z_FAR = 100.0


def load_texture(path: str, name: str) -> Texture:
    """A miniworld `Texture` read with OpenCV: pyglet's own decoder converts pixels with
    regular expressions and takes most of a second per image."""
    image = cv2.imread(path, cv2.IMREAD_COLOR)
    if image is None:
        raise FileNotFoundError(f"{path}: not a readable texture image")
    rgba = np.ascontiguousarray(cv2.cvtColor(image, cv2.COLOR_BGR2RGBA)[::-1])
    height, width = rgba.shape[:2]
    texture = pyglet.image.Texture.create(width, height)
    gl.glBindTexture(texture.target, texture.id)
    gl.glTexImage2D(
        gl.GL_TEXTURE_2D,
        0,
        gl.GL_RGB,
        width,
        height,
        0,
        gl.GL_RGBA,
        gl.GL_UNSIGNED_BYTE,
        rgba.ctypes.data_as(POINTER(gl.GLubyte)),
    )
    gl.glGenerateMipmap(gl.GL_TEXTURE_2D)
    gl.glTexParameteri(gl.GL_TEXTURE_2D, gl.GL_TEXTURE_MAG_FILTER, gl.GL_LINEAR)
    gl.glTexParameteri(gl.GL_TEXTURE_2D, gl.GL_TEXTURE_MIN_FILTER, gl.GL_LINEAR_MIPMAP_LINEAR)
    gl.glBindTexture(gl.GL_TEXTURE_2D, 0)
    return Texture(texture, name)


def _preload_surface_textures() -> None:
    """Put every room surface texture into miniworld's cache, where `Texture.get` (which
    rooms use, without randomisation: variant 1) looks first."""
    names = {
        n for room in ROOM_TYPES.values() for n in (room.surfaces.wall, room.surfaces.floor, room.surfaces.ceiling)
    }
    for name in sorted(names):
        path = get_file_path("textures", f"{name}_1", "png")
        if path not in Texture.tex_cache:
            Texture.tex_cache[path] = load_texture(path, name)


def to_miniworld(x: float, y: float, height: float = 0.0) -> np.ndarray:
    """World (x, y, height) to miniworld's (x, up, z) with ``z = -y``."""
    return np.array([x, height, -y])


class _StaticBox(Box):
    """A furniture part: a coloured box compiled into the static display list."""

    def __init__(self, part: Part):
        sx, sy, sz = part.x[1] - part.x[0], part.z[1] - part.z[0], part.y[1] - part.y[0]
        super().__init__(color="grey", size=[sx, sy, sz])
        self.pos = to_miniworld((part.x[0] + part.x[1]) / 2, (part.y[0] + part.y[1]) / 2, part.z[0])
        self.dir = 0.0
        self.rgb = np.array(part.color)

    def randomize(self, params, rng):
        self.color_vec = self.rgb

    @property
    def is_static(self):
        return True


class _WallPicture(Entity):
    """A picture in a dark frame, facing into its room."""

    _textures: dict[str, Texture] = {}

    def __init__(self, picture: Picture):
        super().__init__()
        if picture.texture not in self._textures:
            self._textures[picture.texture] = load_texture(picture.texture, picture.texture)
        self.tex = self._textures[picture.texture]
        self.picture = picture
        self.pos = to_miniworld(*picture.center)
        self.dir = picture.facing

    @property
    def is_static(self):
        return True

    def render(self):
        p = self.picture
        facing = np.array([math.cos(p.facing), math.sin(p.facing)])
        right = np.array([facing[1], -facing[0]])
        center = np.array(p.center[:2])
        half_w, half_h, frame = p.width / 2, p.height / 2, 0.04

        def corner(u, v, out):
            x, y = center + right * u + facing * out
            return to_miniworld(x, y, p.center[2] + v)

        gl.glDisable(gl.GL_TEXTURE_2D)
        gl.glColor3f(0.12, 0.09, 0.06)
        gl.glBegin(gl.GL_QUADS)
        gl.glNormal3f(*to_miniworld(*facing))
        for u, v in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
            gl.glVertex3f(*corner(u * (half_w + frame), v * (half_h + frame), 0.005))
        gl.glEnd()
        gl.glEnable(gl.GL_TEXTURE_2D)
        gl.glColor3f(1, 1, 1)
        self.tex.bind()
        gl.glBegin(gl.GL_QUADS)
        gl.glNormal3f(*to_miniworld(*facing))
        for (u, v), (s, t) in zip(((-1, -1), (1, -1), (1, 1), (-1, 1)), ((0, 0), (1, 0), (1, 1), (0, 1))):
            gl.glTexCoord2f(s, t)
            gl.glVertex3f(*corner(u * half_w, v * half_h, 0.01))
        gl.glEnd()


class BuildingWorld(MiniWorldEnv):
    """A miniworld world whose geometry is one `Building`."""

    def __init__(self, building: Building, width: int, height: int):
        self.building = building
        # miniworld prints "Falling back to num_samples=4" for its own frame buffers, which
        # are never used here (`_ColorDepthTarget` renders); keep that off every command's output.
        with contextlib.redirect_stdout(io.StringIO()):
            super().__init__(obs_width=width, obs_height=height, window_width=16, window_height=16)

    def load(self, building: Building) -> None:
        self.building = building
        self.reset()

    def _gen_world(self):
        _preload_surface_textures()
        b = self.building
        rooms = []
        for room in b.rooms:
            surfaces = ROOM_TYPES[room.kind].surfaces
            rooms.append(
                self.add_rect_room(
                    min_x=room.x0,
                    max_x=room.x1,
                    min_z=-room.y1,
                    max_z=-room.y0,
                    wall_height=b.wall_height,
                    wall_tex=surfaces.wall,
                    floor_tex=surfaces.floor,
                    ceil_tex=surfaces.ceiling,
                )
            )
        for door in b.doors:
            extent = (
                {"min_z": -door.hi, "max_z": -door.lo} if door.axis == "x" else {"min_x": door.lo, "max_x": door.hi}
            )
            self.connect_rooms(rooms[door.a], rooms[door.b], max_y=door.height, **extent)
        for piece in b.furniture:
            self.entities.extend(_StaticBox(part) for part in piece.parts)
        self.entities.extend(_WallPicture(p) for p in b.pictures)
        x0, y0, x1, y1 = b.bounds
        self.light_center = [(x0 + x1) / 2, b.wall_height - 0.1, -(y0 + y1) / 2]
        self.agent.pos = to_miniworld(*b.rooms[0].center)
        self.agent.dir = 0.0
        self.agent.cam_fwd_disp = 0.0
        self.agent.cam_pitch = 0.0

    def _render_static(self):
        self.light_pos = self.light_center
        super()._render_static()


class _ColorDepthTarget:
    """Single-sample frame buffer with 8-bit RGBA colour and 24-bit depth, read back in one
    pass. Has the ``bind``/``resolve`` pair miniworld's render calls use."""

    def __init__(self, width: int, height: int):
        self.width, self.height = width, height
        self.fbo = gl.GLuint(0)
        gl.glGenFramebuffers(1, byref(self.fbo))
        gl.glBindFramebuffer(gl.GL_FRAMEBUFFER, self.fbo)
        for storage, attachment in (
            (gl.GL_RGBA8, gl.GL_COLOR_ATTACHMENT0),
            (gl.GL_DEPTH_COMPONENT24, gl.GL_DEPTH_ATTACHMENT),
        ):
            buffer = gl.GLuint(0)
            gl.glGenRenderbuffers(1, byref(buffer))
            gl.glBindRenderbuffer(gl.GL_RENDERBUFFER, buffer)
            gl.glRenderbufferStorage(gl.GL_RENDERBUFFER, storage, width, height)
            gl.glFramebufferRenderbuffer(gl.GL_FRAMEBUFFER, attachment, gl.GL_RENDERBUFFER, buffer)
        status = gl.glCheckFramebufferStatus(gl.GL_FRAMEBUFFER)
        gl.glBindFramebuffer(gl.GL_FRAMEBUFFER, 0)
        if status != gl.GL_FRAMEBUFFER_COMPLETE:
            raise RuntimeError(f"OpenGL frame buffer incomplete (status {status:#x})")
        self.rgb = np.empty((height, width, 3), dtype=np.uint8)
        self.zbuffer = np.empty((height, width), dtype=np.float32)

    def bind(self):
        gl.glDisable(gl.GL_MULTISAMPLE)
        gl.glBindFramebuffer(gl.GL_FRAMEBUFFER, self.fbo)
        gl.glViewport(0, 0, self.width, self.height)

    def resolve(self):
        gl.glPixelStorei(gl.GL_PACK_ALIGNMENT, 1)
        gl.glReadPixels(
            0, 0, self.width, self.height, gl.GL_RGB, gl.GL_UNSIGNED_BYTE, self.rgb.ctypes.data_as(POINTER(gl.GLubyte))
        )
        gl.glReadPixels(
            0,
            0,
            self.width,
            self.height,
            gl.GL_DEPTH_COMPONENT,
            gl.GL_FLOAT,
            self.zbuffer.ctypes.data_as(POINTER(gl.GLfloat)),
        )
        gl.glBindFramebuffer(gl.GL_FRAMEBUFFER, 0)
        return self.rgb

    def depth(self) -> np.ndarray:
        """Metric z-depth (metres along the optical axis) of the last render."""
        ndc = 2.0 * self.zbuffer[::-1] - 1.0
        return (2.0 * Z_NEAR * Z_FAR / (Z_FAR + Z_NEAR - ndc * (Z_FAR - Z_NEAR))).astype(np.float32)


_shared_world: BuildingWorld | None = None


def shared_world(building: Building, width: int, height: int) -> BuildingWorld:
    """The process's miniworld world, holding ``building``."""
    global _shared_world
    if _shared_world is None:
        _shared_world = BuildingWorld(building, width, height)
    elif _shared_world.building is not building:
        _shared_world.load(building)
    return _shared_world


class Renderer:
    """Renders RGB (uint8 HxWx3) and metric depth (float32 HxW) of a building from a pose."""

    def __init__(self, camera: CameraConfig):
        self.camera = camera
        self.fov_y = horizontal_to_vertical_fov(camera.hfov_deg, camera.height, camera.width)
        self._target: _ColorDepthTarget | None = None
        self._building: Building | None = None

    def load(self, building: Building) -> None:
        self._building = building
        world = shared_world(building, self.camera.width, self.camera.height)
        if self._target is None:
            self._target = _ColorDepthTarget(self.camera.width, self.camera.height)
        world.agent.cam_height = self.camera.sensor_height
        world.agent.cam_fov_y = self.fov_y

    def render(self, pose: Pose2) -> tuple[np.ndarray, np.ndarray]:
        if self._building is None:
            raise RuntimeError("Renderer.render called before Renderer.load")
        world = shared_world(self._building, self.camera.width, self.camera.height)
        world.agent.cam_height = self.camera.sensor_height
        world.agent.cam_fov_y = self.fov_y
        world.agent.pos = to_miniworld(pose.x, pose.y)
        world.agent.dir = pose.heading
        world.render_obs(self._target)
        rgb = np.flipud(self._target.rgb).copy()
        return rgb, self._target.depth()
