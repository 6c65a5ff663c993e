"""The embedded procedural world. Importing this package makes pyglet headless (EGL), which
must happen before miniworld is imported anywhere in the process."""

import pyglet

pyglet.options["headless"] = True
