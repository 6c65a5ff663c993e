"""The embedded procedural world.

Importing this package prepares the process for miniworld's OpenGL context:
- pyglet goes headless (EGL), which must happen before miniworld is imported;
- triton is kept from loading later unless it is already loaded: its bundled LLVM crashes
  the process when it initialises after Mesa's llvmpipe (our renderer) has loaded its own.
  torch works without triton on the CPU; a process that imports torch before this package
  keeps triton.
"""

import sys

import pyglet

pyglet.options["headless"] = True
if "triton" not in sys.modules:
    sys.modules["triton"] = None
