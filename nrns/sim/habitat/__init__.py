"""The Habitat backend: habitat-sim's Gibson and Matterport3D scenes behind the `Simulator`
protocol (`simulator.py`), with the NRNS authors' scene lists (`scenes.py`)."""
