"""franka-sim support files: the mesh-less FR3 MJCF, its generator, the server launcher."""
