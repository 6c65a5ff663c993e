"""The embedded procedural world.

Importing this package prepares the process for miniworld's OpenGL context:
- pyglet goes headless (EGL), which must happen before miniworld is imported;
- triton is kept from loading later unless it is already loaded: its bundled LLVM crashes
  the process when it initialises after Mesa's llvmpipe (our renderer) has loaded its own.
  torch works without triton on the CPU; a process that imports torch before this package
  keeps triton;
- llvmpipe rasterises in the rendering thread (``LP_NUM_THREADS=0``) unless the variable is
  set: at 120x160 its worker threads cost more CPU than they share out, and evaluations and
  data jobs already run a process per core (same pixels; tools/bench_render_threads.py).
"""

import os
import sys

import pyglet

os.environ.setdefault("LP_NUM_THREADS", "0")
pyglet.options["headless"] = True
if "triton" not in sys.modules:
    sys.modules["triton"] = None
