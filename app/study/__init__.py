"""The study's protocol: the design file, its stored versions and its instruction screens."""
